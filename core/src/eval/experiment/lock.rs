//! Locks that let several processes (on one machine or on the nodes of a cluster sharing a
//! filesystem) and several threads work on one experiment folder: one `flock` per stage folder,
//! per unit and per report. The kernel (or the NFS lock manager) drops a lock when its holder
//! ends, however it ends, so a lock left by a killed process is simply taken over; the holder's
//! host and pid are written into the file so that a waiting process can say whom it waits for.
//!
//! A holder that is stopped (SIGSTOP, a hung node) keeps its lock forever, so a holder also beats:
//! a thread touches the lock file every [`HEARTBEAT`]. A waiter that finds the file silent for
//! [`STALE_AFTER`] moves it aside and takes a new lock at the same path; should the silent holder
//! wake, it finishes its unit too, and as every result is written by an atomic rename, the cost is
//! the duplicated work, never a mixed file.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// How often a holder touches its lock file.
pub const HEARTBEAT: std::time::Duration = std::time::Duration::from_secs(30);
/// A held lock whose file has not been touched for this long belongs to a stopped holder.
pub const STALE_AFTER: std::time::Duration = std::time::Duration::from_mins(10);
/// How often a waiter looks again.
const POLL: std::time::Duration = std::time::Duration::from_millis(500);

/// A held lock; released when dropped (its heartbeat stops with it).
#[derive(Debug)]
pub struct Held {
    _file: std::fs::File,
    /// Dropping it ends the heartbeat thread.
    _beat: Option<std::sync::mpsc::Sender<()>>,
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
    // The beat opens the file by name each time: a duplicate of the locked descriptor would keep
    // the lock held until the thread noticed it should stop.
    let beat = path.to_path_buf();
    let (stop, stopped) = std::sync::mpsc::channel::<()>();
    let spawned = std::thread::Builder::new().name("fpl-lock-heartbeat".into()).spawn(move || {
        while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = stopped.recv_timeout(HEARTBEAT) {
            // A failed touch only makes the lock look stale sooner: nothing to report.
            let _ = std::fs::File::open(&beat).and_then(|f| f.set_modified(std::time::SystemTime::now()));
        }
    });
    Ok(Held { _file: file, _beat: spawned.ok().map(|_| stop) })
}

/// How long the lock file at `path` has been silent (none if it cannot tell).
fn silent_for(path: &Path) -> Option<std::time::Duration> {
    let modified = std::fs::metadata(path).and_then(|m| m.modified()).ok()?;
    std::time::SystemTime::now().duration_since(modified).ok()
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
    acquire_within(path, STALE_AFTER, waiting)
}

/// [`acquire`], taking over a lock whose file has been silent for `stale`.
fn acquire_within(path: &Path, stale: std::time::Duration, waiting: &mut dyn FnMut(&str)) -> Result<Held> {
    let mut told = false;
    loop {
        let file = open(path)?;
        match file.try_lock() {
            Ok(()) => return claim(path, file),
            Err(std::fs::TryLockError::WouldBlock) => {}
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(path, e)),
        }
        let who = holder(path);
        if let Some(silent) = silent_for(path).filter(|s| *s >= stale) {
            waiting(&format!("{who}, silent for {} s (stopped or hung): taking its unit over", silent.as_secs()));
            // Aside, not deleted: the silent holder's file stays for whoever looks into it.
            let aside = path.with_extension(format!("stale-{}", crate::data::now_unix_ms()));
            std::fs::rename(path, &aside).map_err(|e| Error::io(path, e))?;
            continue;
        }
        if !told {
            waiting(&who);
            told = true;
        }
        drop(file);
        std::thread::sleep(POLL);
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

    /// A holder that has stopped (its file untouched for longer than the stale time) is taken
    /// over; a live one is waited for until it lets go (a stopped holder made the wait endless).
    #[test]
    fn a_silent_holder_is_taken_over_and_a_live_one_waited_for() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("unit.lock");
        // A stopped process's lock: held, never touched since an hour ago.
        let stopped = super::open(&path).unwrap_or_else(|e| panic!("{e}"));
        stopped.lock().unwrap_or_else(|e| panic!("{e}"));
        let hour_ago = std::time::SystemTime::now() - std::time::Duration::from_hours(1);
        stopped.set_modified(hour_ago).unwrap_or_else(|e| panic!("{e}"));
        let mut said = Vec::new();
        let took = super::acquire(&path, &mut |m| said.push(m.to_owned())).unwrap_or_else(|e| panic!("{e}"));
        assert!(said.iter().any(|m| m.contains("taking its unit over")), "{said:?}");
        // A live holder: waited for, not taken over (its heartbeat keeps the file fresh).
        let (tx, rx) = std::sync::mpsc::channel();
        let start = std::time::Instant::now();
        let path2 = path.clone();
        let waiter = std::thread::Builder::new().name("lock-waiter".into()).spawn(move || {
            let held = super::acquire_within(&path2, std::time::Duration::from_mins(1), &mut |m| {
                let _ = tx.send(m.to_owned());
            });
            (held.is_ok(), start.elapsed())
        });
        let waiter = waiter.unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(std::time::Duration::from_millis(1500));
        drop(took);
        let (ok, waited) = waiter.join().unwrap_or_else(|_| panic!("the waiter panicked"));
        assert!(ok && waited >= std::time::Duration::from_millis(1400), "{waited:?}");
        let msgs: Vec<String> = rx.try_iter().collect();
        assert!(msgs.iter().all(|m| !m.contains("taking")), "a live holder was taken over: {msgs:?}");
        drop(stopped);
    }
}
