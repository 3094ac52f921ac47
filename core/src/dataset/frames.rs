//! Camera frames of imported episodes, read on demand from the dataset's own files, never all at
//! import: robomimic's raw `uint8` frames from the HDF5 file, LeRobot's videos decoded through
//! FFmpeg's libraries. A [`FrameSource`] is one camera of one episode; it keeps the file open and
//! the last frames it decoded, so playing forward decodes each frame once and scrubbing back
//! within the cache decodes nothing.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use crate::data::{CameraRef, Origin};
use crate::{Error, Result};

/// Frames a source keeps.
const CACHE_FRAMES: usize = 48;

/// One RGB frame, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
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
    Hdf5 { dataset: hdf5::Dataset, key: String, frames: usize },
    Video(Box<Video>),
}

impl FrameSource {
    /// Opens `camera` of the episode `origin` describes; `len` is the episode's number of steps
    /// (one frame per step).
    pub fn open(origin: &Origin, camera: &CameraRef, len: usize) -> Result<Self> {
        let file = PathBuf::from(&camera.file);
        let kind = if is_video(&file) {
            Kind::Video(Box::new(Video::open(&file, camera.from_timestamp, origin.fps)?))
        } else {
            let h = hdf5::File::open(&file)
                .map_err(|e| Error::bad_file(&file, format!("not a readable HDF5 file: {e}")))?;
            let key = format!("{}/obs/{}", origin.key, camera.name);
            let dataset = h.dataset(&key).map_err(|e| Error::bad_file(&file, format!("{key}: {e}")))?;
            let frames = dataset.shape().first().copied().unwrap_or(0);
            if frames == 0 {
                return Err(Error::bad_file(&file, format!("{key}: no frames")));
            }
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
        }
    }
}

fn push(cache: &mut VecDeque<(usize, Frame)>, t: usize, f: Frame) {
    if cache.iter().any(|(i, _)| *i == t) {
        return;
    }
    if cache.len() == CACHE_FRAMES {
        cache.pop_front();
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
    let input =
        ffmpeg_next::format::input(file).map_err(|e| Error::bad_file(file, format!("not a readable video: {e}")))?;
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
        let input = ffmpeg_next::format::input(file).map_err(bad)?;
        let stream = input
            .streams()
            .best(ffmpeg_next::media::Type::Video)
            .ok_or_else(|| Error::bad_file(file, "no video stream"))?;
        let index = stream.index();
        let time_base = f64::from(stream.time_base());
        let ctx = ffmpeg_next::codec::context::Context::from_parameters(stream.parameters()).map_err(bad)?;
        let decoder = ctx.decoder().video().map_err(bad)?;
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
