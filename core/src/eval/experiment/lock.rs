//! Locks that let several processes (on one machine or on the nodes of a cluster sharing a
//! filesystem) and several threads work on one experiment folder: one `flock` per stage folder,
//! per unit and per report. The kernel (or the NFS lock manager) drops a lock when its holder
//! ends, however it ends, so a lock left by a killed process is simply taken over; the holder's
//! host and pid are written into the file so that a waiting process can say whom it waits for.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// A held lock; released when dropped.
#[derive(Debug)]
pub struct Held {
    _file: std::fs::File,
}

/// This machine's name (for lock files and the per-unit cost log).
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown-host".into())
}

/// The lock file of a stage folder: a sibling `<folder>.lock`, so wiping a half-built folder
/// never removes the lock that guards it.
pub fn lock_path_of(dir: &Path) -> PathBuf {
    let name = dir.file_name().map_or_else(|| "stage".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!("{name}.lock"))
}

fn open(path: &Path) -> Result<std::fs::File> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| Error::io(path, e))
}

fn claim(path: &Path, mut file: std::fs::File) -> Result<Held> {
    file.set_len(0).map_err(|e| Error::io(path, e))?;
    writeln!(file, "{} {}", host(), std::process::id()).map_err(|e| Error::io(path, e))?;
    Ok(Held { _file: file })
}

/// Who holds `path` according to its content ("host pid"), for messages.
pub fn holder(path: &Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "?".into())
}

/// Takes the lock at `path`, waiting for its holder if there is one (`waiting` is told whom it
/// waits for, once).
pub fn acquire(path: &Path, waiting: &mut dyn FnMut(&str)) -> Result<Held> {
    let file = open(path)?;
    match file.try_lock() {
        Ok(()) => claim(path, file),
        Err(std::fs::TryLockError::WouldBlock) => {
            waiting(&holder(path));
            file.lock().map_err(|e| Error::io(path, e))?;
            claim(path, file)
        }
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(path, e)),
    }
}

/// Takes the lock at `path` if it is free; None when someone holds it.
pub fn try_acquire(path: &Path) -> Result<Option<Held>> {
    let file = open(path)?;
    match file.try_lock() {
        Ok(()) => claim(path, file).map(Some),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(path, e)),
    }
}

/// Whether someone holds the lock at `path` (a missing file: no), and who by its content. The
/// check takes a free lock for an instant; a process arriving then sees it busy and comes back.
pub fn held_by(path: &Path) -> Result<Option<String>> {
    let file = match std::fs::OpenOptions::new().read(true).write(true).open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    match file.try_lock() {
        Ok(()) => Ok(None),
        Err(std::fs::TryLockError::WouldBlock) => Ok(Some(holder(path))),
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(path, e)),
    }
}

/// Appends one line to a log file shared by processes (created when missing), under the file's
/// own lock so lines from several writers never interleave (also where appends are not atomic,
/// as on NFS).
pub fn append_line(path: &Path, line: &str) -> Result<()> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| Error::io(path, e))?;
    f.lock().map_err(|e| Error::io(path, e))?;
    writeln!(f, "{line}").map_err(|e| Error::io(path, e))?;
    f.sync_data().map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_held_lock_excludes_others_until_dropped_and_names_its_holder() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = super::lock_path_of(&dir.path().join("demos"));
        assert_eq!(path, dir.path().join("demos.lock"));
        let held = super::try_acquire(&path).unwrap_or_else(|e| panic!("{e}")).unwrap_or_else(|| panic!("free"));
        assert!(super::try_acquire(&path).unwrap_or_else(|e| panic!("{e}")).is_none(), "held: not free");
        assert_eq!(super::holder(&path), format!("{} {}", super::host(), std::process::id()));
        assert_eq!(super::held_by(&path).ok().flatten(), Some(super::holder(&path)));
        drop(held);
        assert_eq!(super::held_by(&path).ok().flatten(), None, "free once dropped");
        assert_eq!(super::held_by(&dir.path().join("none.lock")).ok().flatten(), None, "no file: not held");
        let mut waited = false;
        let _again = super::acquire(&path, &mut |_| waited = true).unwrap_or_else(|e| panic!("{e}"));
        assert!(!waited, "a dropped lock is free at once");
    }
}
