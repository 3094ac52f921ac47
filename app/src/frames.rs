//! Camera frames in the browser: JPEG images made on the native side by the one decoder
//! (`fpl_core::dataset::frames`), then shown by the episode view. A [`FrameFeed`] answers for
//! one camera frame of one episode: a bundle's own frames ([`BundleFrames`], `fpl export-web
//! --frames`) or, in the web build, the frames `fpl serve` sends one request at a time.
//!
//! In a bundle, each camera of each episode is two tensors: `frames/<episode>/<camera>`, the
//! episode's JPEG frames one after another (`U8`), and `frame_ends/<episode>/<camera>`, where
//! each frame ends in it (`U32`, one per frame, increasing).

use std::collections::HashMap;

/// `fpl serve`'s frames: at most this many pixels on their longer side, this JPEG quality.
pub const SERVED_SIDE: u32 = 256;
pub const SERVED_QUALITY: u8 = 90;
/// `fpl export-web --frames`: smaller, for a static bundle of every episode.
pub const BUNDLE_SIDE: u32 = 96;
pub const BUNDLE_QUALITY: u8 = 80;

/// One camera frame as the episode view asks for it.
pub enum Fetched {
    Ready(egui::ColorImage),
    /// Asked for; the view is repainted when it comes.
    Waiting,
    Failed(String),
}

/// Where the episode view gets the camera frames of episodes it cannot decode itself.
pub trait FrameFeed {
    /// Frame `t` of camera `camera` (index into the episode's cameras) of `episode`.
    fn frame(&self, episode: &str, camera: usize, t: usize) -> Fetched;
}

/// A JPEG frame decoded for the view, at most 4096 pixels on a side (a frame's header is not
/// trusted with the page's memory); the error names what it is.
pub fn decode_jpeg(bytes: &[u8]) -> Result<egui::ColorImage, String> {
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Jpeg);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(4096);
    limits.max_image_height = Some(4096);
    limits.max_alloc = Some(64 << 20);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| format!("not a readable JPEG frame: {e}"))?.to_rgb8();
    Ok(egui::ColorImage::from_rgb([img.width() as usize, img.height() as usize], img.as_raw()))
}

/// The tensor names of camera `camera` of `episode` in a bundle.
pub fn tensor_names(episode: &str, camera: usize) -> (String, String) {
    (format!("frames/{episode}/{camera}"), format!("frame_ends/{episode}/{camera}"))
}

/// One camera of one episode: its frames' JPEG bytes, end to end, and where each ends.
pub struct Strip {
    data: Vec<u8>,
    ends: Vec<u32>,
}

impl Strip {
    /// Checks that `ends` increase and stay within `data`.
    pub fn new(data: Vec<u8>, ends: Vec<u32>) -> Result<Self, String> {
        let mut at = 0u32;
        for (i, &e) in ends.iter().enumerate() {
            if e < at || e as usize > data.len() {
                return Err(format!("frame {i} ends at byte {e}, outside {at}..{}", data.len()));
            }
            at = e;
        }
        if ends.is_empty() {
            return Err("no frames".into());
        }
        Ok(Self { data, ends })
    }

    /// Frame `t`'s bytes (the last frame past the end: the final observation shows it).
    pub fn get(&self, t: usize) -> &[u8] {
        let t = t.min(self.ends.len() - 1);
        let from = if t == 0 { 0 } else { self.ends[t - 1] as usize };
        &self.data[from..self.ends[t] as usize]
    }

    pub fn len(&self) -> usize {
        self.ends.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// Appends one frame's bytes; refused when the strip would pass 4 GiB.
    pub fn push(&mut self, jpeg: &[u8]) -> Result<(), String> {
        let end = u32::try_from(self.data.len() + jpeg.len()).map_err(|_| "over 4 GiB of frames".to_owned())?;
        self.data.extend_from_slice(jpeg);
        self.ends.push(end);
        Ok(())
    }

    /// An empty strip to [`push`](Self::push) frames into.
    pub fn empty() -> Self {
        Self { data: Vec::new(), ends: Vec::new() }
    }

    /// A strip from its two tensors' bytes (the ends little-endian `U32`), checked as [`Strip::new`].
    pub fn from_parts(data: Vec<u8>, ends: &[u8]) -> Result<Self, String> {
        if !ends.len().is_multiple_of(4) {
            return Err(format!("{} bytes of frame ends, not a whole number of U32", ends.len()));
        }
        Self::new(data, ends.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    /// The two tensors' bytes: the frames and the ends (little-endian `U32`).
    pub fn into_parts(self) -> (Vec<u8>, Vec<u8>) {
        (self.data, self.ends.iter().flat_map(|e| e.to_le_bytes()).collect())
    }
}

/// The frames a bundle carries, by episode and camera.
#[derive(Default)]
pub struct BundleFrames {
    pub strips: HashMap<(String, usize), Strip>,
}

impl FrameFeed for BundleFrames {
    fn frame(&self, episode: &str, camera: usize, t: usize) -> Fetched {
        match self.strips.get(&(episode.to_owned(), camera)) {
            Some(s) => match decode_jpeg(s.get(t)) {
                Ok(img) => Fetched::Ready(img),
                Err(e) => Fetched::Failed(format!("episode {episode}, frame {t}: {e}")),
            },
            None => Fetched::Failed("the bundle has no frames of this camera (export it with --frames)".into()),
        }
    }
}

/// Every frame of camera `camera` of the imported episode `meta`, as the browser gets them.
#[cfg(feature = "native")]
pub fn encode_strip(
    meta: &fpl_core::data::EpisodeMeta,
    camera: usize,
    side: u32,
    quality: u8,
) -> anyhow::Result<Strip> {
    let origin = meta.origin.as_ref().ok_or_else(|| anyhow::anyhow!("episode {} has no camera", meta.id))?;
    let cam = origin.cameras.get(camera).ok_or_else(|| anyhow::anyhow!("episode {}: no camera {camera}", meta.id))?;
    let mut source = fpl_core::dataset::frames::FrameSource::open(origin, cam, meta.len)?;
    let mut strip = Strip::empty();
    // One frame per step and the final observation's (the last frame again).
    for t in 0..meta.len.max(1) {
        let jpeg = source.frame(t)?.to_jpeg(side, quality)?;
        strip.push(&jpeg).map_err(|e| anyhow::anyhow!("episode {}: {e}", meta.id))?;
    }
    Ok(strip)
}

#[cfg(test)]
mod tests {
    use super::Strip;

    #[test]
    fn a_strip_refuses_ends_outside_its_bytes_and_returns_each_frame() {
        assert!(Strip::new(vec![0; 10], vec![4, 3]).is_err(), "decreasing ends");
        assert!(Strip::new(vec![0; 10], vec![4, 11]).is_err(), "past the bytes");
        assert!(Strip::new(vec![0; 10], vec![]).is_err(), "no frames");
        let mut s = Strip::empty();
        s.push(b"ab").unwrap();
        s.push(b"cde").unwrap();
        assert_eq!((s.get(0), s.get(1), s.get(7)), (&b"ab"[..], &b"cde"[..], &b"cde"[..]));
        let (data, ends) = s.into_parts();
        assert!(Strip::from_parts(data.clone(), &ends[..7]).is_err(), "ends cut inside a U32");
        let again = Strip::from_parts(data, &ends).unwrap();
        assert_eq!(again.get(1), b"cde");
    }
}
