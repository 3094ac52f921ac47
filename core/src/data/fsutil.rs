//! Crash-safe file replacement: write a temporary sibling, fsync, rename over the target.

use std::io::Write as _;
use std::path::Path;

use crate::{Error, Result};

/// Reads a JSON file; errors name the file and say what it should have held (`what`).
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::bad_file(path, format!("bad {what}: {e}")))
}

/// Writes `value` as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    write_atomic(path, &bytes)
}

/// Replaces `path` with `bytes` so that a crash leaves either the old or the new content, never a
/// mix, and once it returns Ok the new content survives a crash (file and folder synced).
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
    // Persist the rename itself: until the folder is synced, a crash can bring the old file back
    // after the caller was told the new one is saved, so a failed sync is an error.
    #[cfg(not(target_arch = "wasm32"))]
    {
        let d = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        std::fs::File::open(d).and_then(|f| f.sync_all()).map_err(|e| Error::io(d, e))?;
    }
    Ok(())
}

#[cfg(test)]
thread_local! {
    /// Test hook: how many of this thread's next [`sync_data`] calls fail.
    pub(crate) static FAILING_SYNCS: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// fsync of `file`'s data (its content and size). Unit tests can make calls fail through
/// `FAILING_SYNCS`, as a disk that reports an error after the write would.
pub(crate) fn sync_data(file: &std::fs::File) -> std::io::Result<()> {
    #[cfg(test)]
    if FAILING_SYNCS.with(|n| {
        let left = n.get();
        n.set(left.saturating_sub(1));
        left > 0
    }) {
        return Err(std::io::Error::other("injected fsync failure"));
    }
    file.sync_data()
}

/// FNV-1a over `parts`, each followed by a 0 byte, as 16 hex digits: a short stable id of data.
pub fn fnv1a_hex<'a>(parts: impl IntoIterator<Item = &'a str>) -> String {
    fnv1a_bytes_hex(parts.into_iter().map(str::as_bytes))
}

/// [`fnv1a_hex`] over byte strings.
pub fn fnv1a_bytes_hex<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in parts.into_iter().flat_map(|s| s.iter().copied().chain(std::iter::once(0))) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}
