//! Camera frames of imported episodes, read on demand: one frame at a time from the dataset's
//! own file, never all at import.

use std::path::Path;

use crate::data::{CameraRef, Origin};
use crate::{Error, Result};

/// One RGB frame, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// Frame `t` (observation index; the final observation shows the last frame) of `camera` of the
/// episode `origin` describes.
pub fn read_frame(origin: &Origin, camera: &CameraRef, t: usize) -> Result<Frame> {
    let file = Path::new(&camera.file);
    if file.extension().is_some_and(|e| e.eq_ignore_ascii_case("mp4")) {
        return Err(Error::bad_file(file, "decoding video frames is not part of this build yet"));
    }
    let h = hdf5::File::open(file).map_err(|e| Error::bad_file(file, format!("not a readable HDF5 file: {e}")))?;
    let key = format!("{}/obs/{}", origin.key, camera.name);
    let ds = h.dataset(&key).map_err(|e| Error::bad_file(file, format!("{key}: {e}")))?;
    let n = ds.shape().first().copied().unwrap_or(0);
    if n == 0 {
        return Err(Error::bad_file(file, format!("{key}: no frames")));
    }
    let frame: ndarray::Array3<u8> = ds
        .read_slice(ndarray::s![t.min(n - 1), .., .., ..])
        .map_err(|e| Error::bad_file(file, format!("{key}: frame {t}: {e}")))?;
    let (height, width, _) = frame.dim();
    Ok(Frame { width: width as u32, height: height as u32, rgb: frame.iter().copied().collect() })
}
