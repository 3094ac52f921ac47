//! A ceiling on the memory libhdf5 may take while it parses an imported file. libhdf5 sizes some
//! buffers from the file itself, unchecked: a variable-length string's length comes from the
//! global heap, so a damaged 18 kB robomimic file made it allocate 2 GiB, twice, for `env_args`.
//! In a process that does nothing but read one dataset (`fpl import`'s reader child, the import
//! fuzz worker), [`enable`] makes each libhdf5 call of the readers run under a soft
//! `RLIMIT_DATA` of what the process holds plus what that call may need: an allocation past it
//! fails, libhdf5 returns an error, and the file is refused. Everywhere else (the workbench
//! reading frames on several threads, tests) nothing is limited, since the limit is the whole
//! process's.

use std::sync::atomic::{AtomicBool, Ordering};

static ENABLED: AtomicBool = AtomicBool::new(false);

/// Room beyond what a call's checked sizes need: libhdf5's metadata and chunk caches, and the
/// allocator's own step (`fpl` has glibc grow its heap by 64 MiB at a time, `M_TOP_PAD` in
/// main.rs: a ceiling of 64 MiB made every small allocation fail).
pub(super) const SLACK: u64 = 256 << 20;

/// Limits libhdf5's calls in the readers from now on. Call only in a process that reads one
/// dataset and does nothing else meanwhile: another thread's allocation during a call could fail.
pub fn enable() {
    ENABLED.store(true, Ordering::Relaxed);
}

/// While alive (where [`enable`] was called), the process may take `bytes` more than it holds.
pub(super) struct Ceiling {
    /// The soft limit to restore.
    before: Option<u64>,
}

/// A ceiling of `bytes` above what the process holds now; no ceiling unless [`enable`]d.
pub(super) fn ceiling(bytes: u64) -> Ceiling {
    if !ENABLED.load(Ordering::Relaxed) {
        return Ceiling { before: None };
    }
    let before = data_now().and_then(|held| set_soft_limit(held.saturating_add(bytes)));
    Ceiling { before }
}

impl Drop for Ceiling {
    fn drop(&mut self) {
        if let Some(before) = self.before {
            set_soft_limit(before);
        }
    }
}

/// `f` under a ceiling of `bytes` (see [`ceiling`]).
pub(super) fn within<T>(bytes: u64, f: impl FnOnce() -> T) -> T {
    let _ceiling = ceiling(bytes);
    f()
}

/// The process's data size as `RLIMIT_DATA` counts it (`VmData`), in bytes.
fn data_now() -> Option<u64> {
    Some(crate::data::status_kib("self", "VmData")? * 1024)
}

/// Sets the soft `RLIMIT_DATA` to `bytes` (at most the hard limit); the soft limit it had.
#[cfg(target_os = "linux")]
#[allow(unsafe_code, reason = "getrlimit and setrlimit are the only way to set a process's data limit")]
fn set_soft_limit(bytes: u64) -> Option<u64> {
    let mut now = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the limits into `now`, which lives across the call.
    if unsafe { libc::getrlimit(libc::RLIMIT_DATA, &raw mut now) } != 0 {
        return None;
    }
    let next = libc::rlimit { rlim_cur: bytes.min(now.rlim_max), rlim_max: now.rlim_max };
    // SAFETY: setrlimit only reads `next`.
    if unsafe { libc::setrlimit(libc::RLIMIT_DATA, &raw const next) } != 0 {
        return None;
    }
    Some(now.rlim_cur)
}

#[cfg(not(target_os = "linux"))]
fn set_soft_limit(_bytes: u64) -> Option<u64> {
    None
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    /// The data size is read, and a ceiling is not set unless enabled (this test process runs
    /// other tests on other threads: it never enables it).
    #[test]
    fn a_ceiling_is_set_only_where_enabled() {
        let held = super::data_now().unwrap();
        assert!(held > 1 << 20, "{held}");
        assert!(super::ceiling(0).before.is_none());
    }
}
