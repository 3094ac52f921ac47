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
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::encode(path.display(), e))?;
    write_atomic(path, &bytes)
}

/// Replaces `path` with `bytes` so that a crash leaves either the old or the new content, never a
/// mix, and once it returns Ok the new content survives a crash (file and folder synced).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    replace(path, bytes, false)
}

/// [`write_atomic`] for a secret: the file is readable and writable by its owner only (mode
/// 0600), from its first byte, whatever the mode of the file it replaces.
pub fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    replace(path, bytes, true)
}

fn replace(path: &Path, bytes: &[u8], private: bool) -> Result<()> {
    let Some(dir) = path.parent() else {
        return Err(Error::Invalid(format!("{}: no parent folder", path.display())));
    };
    let tmp = temp_sibling(path);
    let written = (|| {
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create_new(true);
        #[cfg(unix)]
        if private {
            use std::os::unix::fs::OpenOptionsExt as _;
            options.mode(0o600);
        }
        #[cfg(not(unix))]
        let _ = private;
        let mut f = options.open(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    // Persist the rename itself: until the folder is synced, a crash can bring the old file back
    // after the caller was told the new one is saved, so a failed sync is an error.
    sync_dir(dir)
}

/// A temporary name next to `path` that no other writer uses: `.{name}.{pid}.{n}.tmp`, `n`
/// counting this process's temporary files (two writers of one file, in one process or two, never
/// write into or rename each other's half-written file).
pub fn temp_sibling(path: &Path) -> std::path::PathBuf {
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// A memory field of `/proc/<pid>/status` ("VmHWM", "VmRSS", "VmData") in KiB; `pid` may be
/// "self".
pub fn status_kib(pid: &str, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.strip_prefix(field).is_some_and(|r| r.starts_with(':')))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
thread_local! {
    /// Test hook: how many folder syncs this thread made.
    pub(crate) static DIR_SYNCS: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// fsync of the folder `dir` (an empty path is the working folder): makes a file created or
/// renamed in it survive a crash. A failed sync is an error naming the folder.
pub fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(test)]
    DIR_SYNCS.with(|n| n.set(n.get() + 1));
    #[cfg(not(target_arch = "wasm32"))]
    {
        let d = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        std::fs::File::open(d).and_then(|f| f.sync_all()).map_err(|e| Error::io(d, e))?;
    }
    #[cfg(target_arch = "wasm32")]
    let _ = dir;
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    /// Two writers replacing one file at once: every write succeeds and the file always holds one
    /// writer's whole content (a shared temporary name made one writer rename the other's
    /// half-written file, or fail to find its own).
    #[test]
    fn two_writers_of_one_file_never_mix_or_fail() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("shared.json");
        let contents: Vec<Vec<u8>> = (0..2u8).map(|k| vec![b'a' + k; 64 * 1024]).collect();
        std::thread::scope(|s| {
            for c in &contents {
                let path = &path;
                s.spawn(move || {
                    for _ in 0..100 {
                        super::write_atomic(path, c).unwrap();
                        let now = std::fs::read(path).unwrap();
                        assert!(now.len() == c.len() && (now[0] == b'a' || now[0] == b'b'));
                        assert!(now.iter().all(|&b| b == now[0]), "a mix of two writes");
                    }
                });
            }
        });
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["shared.json"], "no temporary file is left behind");
    }
}
