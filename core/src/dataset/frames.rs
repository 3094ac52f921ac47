//! Camera frames of imported episodes, read on demand from the dataset's own files, never all at
//! import: robomimic's raw `uint8` frames from the HDF5 file, LeRobot's videos decoded through
//! FFmpeg's libraries. A [`FrameSource`] is one camera of one episode; it keeps the file open and
//! the last frames it decoded, so playing forward decodes each frame once and scrubbing back
//! within the cache decodes nothing.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use crate::data::{CameraRef, Origin};
use crate::{Error, Result};

/// Frames a source keeps, and at most how many bytes of them (the oldest go first).
const CACHE_FRAMES: usize = 48;
const CACHE_BYTES: usize = 256 << 20;

/// One RGB frame, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Frame {
    /// The frame as JPEG (`quality` 1 to 100), shrunk first (aspect kept, triangle filter) when
    /// its longer side is over `max_side` pixels: what the browser gets (`fpl serve`,
    /// `fpl export-web --frames`).
    pub fn to_jpeg(&self, max_side: u32, quality: u8) -> Result<Vec<u8>> {
        let bad = |e: String| Error::Invalid(format!("frame of {} x {}: {e}", self.width, self.height));
        let img = image::RgbImage::from_raw(self.width, self.height, self.rgb.clone())
            .ok_or_else(|| bad(format!("{} bytes, not 3 per pixel", self.rgb.len())))?;
        let long = self.width.max(self.height);
        let img = if long > max_side && max_side > 0 {
            let (w, h) = (
                (u64::from(self.width) * u64::from(max_side) / u64::from(long)).max(1) as u32,
                (u64::from(self.height) * u64::from(max_side) / u64::from(long)).max(1) as u32,
            );
            image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle)
        } else {
            img
        };
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
            .encode_image(&img)
            .map_err(|e| bad(e.to_string()))?;
        Ok(out)
    }
}

/// One camera of one imported episode, open for reading frames.
pub struct FrameSource {
    file: PathBuf,
    kind: Kind,
    /// The last frame index the episode has (its steps: the final observation shows this one).
    last: usize,
    cache: VecDeque<(usize, Frame)>,
}

enum Kind {
    Hdf5 {
        dataset: hdf5::Dataset,
        key: String,
        frames: usize,
    },
    Video(Box<Video>),
    /// A LeRobot `image` feature: the episode's encoded frames (PNG), in order.
    Images {
        key: String,
        encoded: Vec<Vec<u8>>,
    },
}

impl FrameSource {
    /// Opens `camera` of the episode `origin` describes; `len` is the episode's number of steps
    /// (one frame per step).
    pub fn open(origin: &Origin, camera: &CameraRef, len: usize) -> Result<Self> {
        let file = PathBuf::from(&camera.file);
        let kind = if let Some(row) = camera.row {
            let encoded = image_rows(&file, &camera.name, row, len)?;
            Kind::Images { key: camera.name.clone(), encoded }
        } else if is_video(&file) {
            Kind::Video(Box::new(Video::open(&file, camera.from_timestamp, origin.fps)?))
        } else {
            let h = hdf5::File::open(&file)
                .map_err(|e| Error::bad_file(&file, format!("not a readable HDF5 file: {e}")))?;
            let key = format!("{}/obs/{}", origin.key, camera.name);
            let dataset = h.dataset(&key).map_err(|e| Error::bad_file(&file, format!("{key}: {e}")))?;
            let shape = dataset.shape();
            let frames = shape.first().copied().unwrap_or(0);
            if frames == 0 {
                return Err(Error::bad_file(&file, format!("{key}: no frames")));
            }
            let side = |i: usize| shape.get(i).copied().unwrap_or(0) as u64;
            super::check_frame(side(1), side(2), &camera.name, &file)?;
            Kind::Hdf5 { dataset, key, frames }
        };
        Ok(Self { file, kind, last: len.saturating_sub(1), cache: VecDeque::new() })
    }

    /// Frame `t` (observation index; the final observation shows the last frame).
    pub fn frame(&mut self, t: usize) -> Result<Frame> {
        let t = t.min(self.last);
        if let Some((_, f)) = self.cache.iter().find(|(i, _)| *i == t) {
            return Ok(f.clone());
        }
        match &mut self.kind {
            Kind::Hdf5 { dataset, key, frames } => {
                let i = t.min(*frames - 1);
                let a: ndarray::Array3<u8> = dataset
                    .read_slice(ndarray::s![i, .., .., ..])
                    .map_err(|e| Error::bad_file(&self.file, format!("{key}: frame {i}: {e}")))?;
                let (height, width, _) = a.dim();
                let f = Frame { width: width as u32, height: height as u32, rgb: a.iter().copied().collect() };
                push(&mut self.cache, t, f.clone());
                Ok(f)
            }
            Kind::Video(v) => {
                let file = self.file.clone();
                v.frame(t, &mut self.cache).map_err(|e| Error::bad_file(&file, e))
            }
            Kind::Images { key, encoded } => {
                let bad = |why: String| Error::bad_file(&self.file, format!("{key}: frame {t}: {why}"));
                let bytes =
                    encoded.get(t.min(encoded.len().saturating_sub(1))).ok_or_else(|| bad("no frame".into()))?;
                let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
                    .map_err(|e| bad(format!("not a readable PNG: {e}")))?;
                super::check_frame(u64::from(img.height()), u64::from(img.width()), key, &self.file)?;
                let rgb = img.to_rgb8();
                let f = Frame { width: rgb.width(), height: rgb.height(), rgb: rgb.into_raw() };
                push(&mut self.cache, t, f.clone());
                Ok(f)
            }
        }
    }
}

/// The encoded frames of camera `key` in rows `first..first + len` of the parquet `file` (LeRobot
/// stores an image feature as a struct of `bytes` and `path`; the bytes are the frame).
fn image_rows(file: &Path, key: &str, first: u64, len: usize) -> Result<Vec<Vec<u8>>> {
    use arrow_array::Array as _;
    use arrow_array::cast::AsArray as _;
    let bad = |why: String| Error::bad_file(file, format!("column '{key}': {why}"));
    let first = usize::try_from(first).map_err(|_| bad("row out of range".into()))?;
    let mut out = Vec::with_capacity(len.min(1 << 16));
    let mut at = 0usize;
    for batch in super::columns::read_parquet(file)? {
        let n = batch.num_rows();
        if at + n > first && out.len() < len {
            let col = super::columns::column(&batch, key, file)?;
            let bytes = col
                .as_struct_opt()
                .and_then(|s| s.column_by_name("bytes"))
                .and_then(|b| b.as_binary_opt::<i32>().cloned())
                .ok_or_else(|| bad(format!("type {} is not an image struct of bytes and path", col.data_type())))?;
            for r in first.saturating_sub(at)..n {
                if out.len() == len {
                    break;
                }
                if bytes.is_null(r) {
                    return Err(bad(format!("row {} has no image", at + r)));
                }
                out.push(bytes.value(r).to_vec());
            }
        }
        at += n;
    }
    if out.len() < len {
        return Err(bad(format!("{} of the episode's {len} frames are in the file", out.len())));
    }
    Ok(out)
}

/// Keeps `f` as frame `t`, dropping the oldest frames past [`CACHE_FRAMES`] or [`CACHE_BYTES`].
fn push(cache: &mut VecDeque<(usize, Frame)>, t: usize, f: Frame) {
    if cache.iter().any(|(i, _)| *i == t) {
        return;
    }
    let mut bytes: usize = cache.iter().map(|(_, c)| c.rgb.len()).sum();
    while !cache.is_empty() && (cache.len() >= CACHE_FRAMES || bytes + f.rgb.len() > CACHE_BYTES) {
        if let Some((_, old)) = cache.pop_front() {
            bytes -= old.rgb.len();
        }
    }
    cache.push_back((t, f));
}

fn is_video(file: &Path) -> bool {
    file.extension().is_some_and(|e| e.eq_ignore_ascii_case("mp4") || e.eq_ignore_ascii_case("mkv"))
}

/// Frame `t` of `camera`, opening the file for this one read (the import test; views keep a
/// [`FrameSource`]).
pub fn read_frame(origin: &Origin, camera: &CameraRef, len: usize, t: usize) -> Result<Frame> {
    FrameSource::open(origin, camera, len)?.frame(t)
}

/// Seconds of video in `file` (its longest video stream), for the import's length check.
pub fn video_seconds(file: &Path) -> Result<f64> {
    init()?;
    let input = open_input(file).map_err(|e| Error::bad_file(file, format!("not a readable video: {e}")))?;
    let stream = input
        .streams()
        .best(ffmpeg_next::media::Type::Video)
        .ok_or_else(|| Error::bad_file(file, "no video stream"))?;
    let tb = f64::from(stream.time_base());
    let frames = stream.frames();
    let rate = f64::from(stream.avg_frame_rate());
    // The container's own duration where it has one; else frames / rate.
    Ok(if stream.duration() > 0 {
        stream.duration() as f64 * tb
    } else if frames > 0 && rate > 0.0 {
        frames as f64 / rate
    } else {
        input.duration() as f64 / f64::from(ffmpeg_next::ffi::AV_TIME_BASE)
    })
}

/// `file` opened for demuxing through FFmpeg's file protocol only (no network, pipe or concat
/// protocol whatever the name says).
fn open_input(file: &Path) -> std::result::Result<ffmpeg_next::format::context::Input, ffmpeg_next::Error> {
    let mut options = ffmpeg_next::Dictionary::new();
    options.set("protocol_whitelist", "file");
    ffmpeg_next::format::input_with_dictionary(file, options)
}

fn init() -> Result<()> {
    ffmpeg_next::init().map_err(|e| Error::Invalid(format!("FFmpeg's libraries did not start: {e}")))?;
    // Their notices (the decoder's version on every open) are not for the user; errors come back
    // as values.
    ffmpeg_next::util::log::set_level(ffmpeg_next::util::log::Level::Fatal);
    Ok(())
}

/// A video file and its decoder, positioned after the last frame it returned.
struct Video {
    input: ffmpeg_next::format::context::Input,
    stream: usize,
    decoder: ffmpeg_next::decoder::Video,
    scaler: ffmpeg_next::software::scaling::Context,
    time_base: f64,
    from: f64,
    fps: f64,
    /// The episode frame index of the last frame decoded (None: before the first, or after a seek).
    at: Option<usize>,
}

impl Video {
    fn open(file: &Path, from: f64, fps: f32) -> Result<Self> {
        init()?;
        let bad = |e: ffmpeg_next::Error| Error::bad_file(file, format!("video: {e}"));
        let input = open_input(file).map_err(bad)?;
        let stream = input
            .streams()
            .best(ffmpeg_next::media::Type::Video)
            .ok_or_else(|| Error::bad_file(file, "no video stream"))?;
        let index = stream.index();
        let time_base = f64::from(stream.time_base());
        let ctx = ffmpeg_next::codec::context::Context::from_parameters(stream.parameters()).map_err(bad)?;
        let decoder = ctx.decoder().video().map_err(bad)?;
        super::check_frame(u64::from(decoder.height()), u64::from(decoder.width()), "video", file)?;
        let scaler = ffmpeg_next::software::scaling::Context::get(
            decoder.format(),
            decoder.width(),
            decoder.height(),
            ffmpeg_next::format::Pixel::RGB24,
            decoder.width(),
            decoder.height(),
            ffmpeg_next::software::scaling::Flags::BILINEAR,
        )
        .map_err(bad)?;
        Ok(Self { input, stream: index, decoder, scaler, time_base, from, fps: f64::from(fps), at: None })
    }

    /// Decodes forward to frame `t` (seeking first when `t` is behind, or far ahead), caching
    /// every frame of the episode it passes.
    fn frame(&mut self, t: usize, cache: &mut VecDeque<(usize, Frame)>) -> std::result::Result<Frame, String> {
        let far = (2.0 * self.fps) as usize;
        if self.at.is_none_or(|a| a >= t || t > a + far) {
            let ts = ((self.from + t as f64 / self.fps) * f64::from(ffmpeg_next::ffi::AV_TIME_BASE)) as i64;
            self.input.seek(ts, ..ts + 1).map_err(|e| format!("seek to frame {t}: {e}"))?;
            self.decoder.flush();
            self.at = None;
        }
        let mut decoded = ffmpeg_next::frame::Video::empty();
        let mut packet = ffmpeg_next::Packet::empty();
        let mut eof = false;
        loop {
            while self.decoder.receive_frame(&mut decoded).is_ok() {
                let pts = decoded.timestamp().or(decoded.pts()).unwrap_or(0);
                let secs = pts as f64 * self.time_base - self.from;
                let i = (secs * self.fps).round();
                if i < 0.0 {
                    continue;
                }
                let i = i as usize;
                let mut rgb = ffmpeg_next::frame::Video::empty();
                self.scaler.run(&decoded, &mut rgb).map_err(|e| format!("frame {i}: {e}"))?;
                let f = to_frame(&rgb);
                self.at = Some(i);
                push(cache, i, f.clone());
                if i >= t {
                    return Ok(f);
                }
            }
            if eof {
                return Err(format!(
                    "frame {t} ({:.3} s) is past the end of the video",
                    self.from + t as f64 / self.fps
                ));
            }
            match packet.read(&mut self.input) {
                Ok(()) if packet.stream() == self.stream => {
                    self.decoder.send_packet(&packet).map_err(|e| format!("decoding: {e}"))?;
                }
                Ok(()) => {}
                Err(ffmpeg_next::Error::Eof) => {
                    eof = true;
                    let _ = self.decoder.send_eof();
                }
                Err(e) => return Err(format!("reading: {e}")),
            }
        }
    }
}

fn to_frame(rgb: &ffmpeg_next::frame::Video) -> Frame {
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let stride = rgb.stride(0);
    let data = rgb.data(0);
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        out.extend_from_slice(&data[y * stride..y * stride + w * 3]);
    }
    Frame { width: w as u32, height: h as u32, rgb: out }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;

    use super::{CACHE_BYTES, CACHE_FRAMES, Frame, push};

    #[test]
    fn the_cache_keeps_at_most_its_frames_and_its_bytes() {
        let frame = |bytes: usize| Frame { width: 1, height: 1, rgb: vec![0; bytes] };
        let mut cache = VecDeque::new();
        for t in 0..100 {
            push(&mut cache, t, frame(10));
        }
        assert_eq!(cache.len(), CACHE_FRAMES);
        assert_eq!(cache.front().map(|c| c.0), Some(100 - CACHE_FRAMES));
        // Frames of 100 MB each: at most two fit in 256 MB.
        let mut big = VecDeque::new();
        for t in 0..5 {
            push(&mut big, t, frame(100 << 20));
            assert!(big.iter().map(|(_, f)| f.rgb.len()).sum::<usize>() <= CACHE_BYTES);
        }
        assert_eq!(big.iter().map(|c| c.0).collect::<Vec<_>>(), [3, 4]);
    }
}
