//! Crash-safe file replacement: write a temporary sibling, fsync, rename over the target.

use std::io::Write as _;
use std::path::Path;

use crate::{Error, Result};

/// Replaces `path` with `bytes` so that a crash leaves either the old or the new content, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let Some(dir) = path.parent() else {
        return Err(Error::Invalid(format!("{}: no parent folder", path.display())));
    };
    let name = path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.tmp"));
    {
        let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
    #[cfg(not(target_arch = "wasm32"))]
    if let Ok(d) = std::fs::File::open(dir) {
        // Persist the rename itself; failure here only weakens durability, not correctness.
        let _ = d.sync_all();
    }
    Ok(())
}
