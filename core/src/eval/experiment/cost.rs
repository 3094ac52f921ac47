//! What a unit cost its process: CPU seconds (user + system, every thread) and peak resident
//! memory, read from Linux's /proc (the numbers a cluster job is sized by). Exact when the
//! process computes one unit at a time (`fpl experiment run-unit`, `fpl experiment --jobs 1`).

use std::time::Instant;

/// A measurement in progress.
pub struct Meter {
    wall: Instant,
    cpu: Option<f64>,
}

/// What a finished unit cost.
#[derive(Clone, Copy, Debug)]
pub struct Cost {
    pub wall_seconds: f64,
    pub cpu_seconds: Option<f64>,
    pub peak_rss_mib: Option<f64>,
}

/// The process's CPU seconds so far (utime + stime, in the kernel's fixed 100 Hz user ticks).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count from after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, so 12 and 13 after the name.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// The process's peak resident memory (VmHWM) in MiB.
fn peak_rss_mib() -> Option<f64> {
    Some(crate::data::status_kib("self", "VmHWM")? as f64 / 1024.0)
}

impl Meter {
    /// Starts measuring; `exclusive`: this process computes only this unit until `finish`, so
    /// the peak memory is reset (Linux's clear_refs) and CPU time is attributed to the unit.
    pub fn start(exclusive: bool) -> Self {
        let cpu = if exclusive {
            // "5" resets the peak resident set size to the current one (Linux 4.0 and later).
            let _ = std::fs::write("/proc/self/clear_refs", "5");
            cpu_seconds()
        } else {
            None
        };
        Self { wall: Instant::now(), cpu }
    }

    /// The unit's cost (CPU and memory only when started exclusive).
    pub fn finish(&self) -> Cost {
        Cost {
            wall_seconds: self.wall.elapsed().as_secs_f64(),
            cpu_seconds: self.cpu.and_then(|c0| cpu_seconds().map(|c| c - c0)),
            peak_rss_mib: self.cpu.and_then(|_| peak_rss_mib()),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn cpu_time_and_peak_memory_are_read_on_linux() {
        let m = super::Meter::start(true);
        let v: Vec<u8> = vec![1; 64 << 20];
        let mut x = 0u64;
        for i in 0..40_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i ^ u64::from(v[(i as usize) % v.len()]));
        }
        let c = m.finish();
        assert!(x != 1 && c.wall_seconds > 0.0);
        assert!(c.cpu_seconds.is_some_and(|s| s >= 0.0), "{c:?}");
        assert!(c.peak_rss_mib.is_some_and(|p| p >= 64.0), "{c:?}");
        assert!(super::Meter::start(false).finish().cpu_seconds.is_none());
    }
}
