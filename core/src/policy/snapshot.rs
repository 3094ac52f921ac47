//! Snapshots of a policy run in progress: every `every` steps the whole state of the run (weights,
//! AdamW's moments and moving average, the sampler's random state and the losses so far) is
//! written to one file, so a run killed midway (a preempted cluster job,
//! a killed experiment unit) continues from its last snapshot and ends with the same weights, bit
//! for bit, as a run that was never stopped. A snapshot belongs to one set of inputs (its `key`:
//! the settings, the network and the data); a snapshot with another key is ignored.
//!
//! The file: one line of JSON (the small state, the lengths of the weight tensors and a checksum),
//! then the tensors as little-endian f32, in order: weights, first moments, second moments, moving
//! average (when kept). The checksum is FNV-1a over
//! the whole file with the checksum's own digits as zeros: a changed byte anywhere is refused, not
//! resumed from.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::nn::Grads;
use crate::{Error, Result};

/// Where and how often a run writes its snapshot.
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub path: PathBuf,
    pub every: usize,
}

/// The state of a run after `step` steps.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RunState {
    pub step: usize,
    pub params: Grads,
    pub m: Grads,
    pub v: Grads,
    pub t: i32,
    pub ema: Option<Grads>,
    pub rng: [u64; 4],
    pub losses: Vec<(usize, f32)>,
    pub acc: f64,
    pub acc_n: usize,
}

/// Floats are kept as their bits: JSON numbers do not always read back to the same f64.
#[derive(Serialize, Deserialize)]
struct Header {
    key: String,
    step: usize,
    t: i32,
    rng: [u64; 4],
    losses: Vec<(usize, u32)>,
    acc: u64,
    acc_n: usize,
    has_ema: bool,
    lengths: Vec<usize>,
    /// [`fnv1a_bytes_hex`](crate::data::fnv1a_bytes_hex) of the file with these 16 digits zeroed.
    #[serde(default)]
    check: String,
}

/// The checksum's digits while it is computed.
const ZEROS: &str = "0000000000000000";

/// The byte range of the checksum's digits in `header` (the file's first line).
fn check_digits(header: &[u8]) -> Option<std::ops::Range<usize>> {
    let tag = b"\"check\":\"";
    let at = header.windows(tag.len()).position(|w| w == tag)? + tag.len();
    (at + ZEROS.len() <= header.len()).then(|| at..at + ZEROS.len())
}

fn put(out: &mut Vec<u8>, g: &Grads) {
    for v in g.iter().flatten() {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Writes `state` (atomically: a crash leaves the previous snapshot or this one).
pub(crate) fn save(path: &Path, key: &str, state: &RunState) -> Result<()> {
    let header = Header {
        key: key.to_owned(),
        step: state.step,
        t: state.t,
        rng: state.rng,
        losses: state.losses.iter().map(|&(s, l)| (s, l.to_bits())).collect(),
        acc: state.acc.to_bits(),
        acc_n: state.acc_n,
        has_ema: state.ema.is_some(),
        lengths: state.params.iter().map(Vec::len).collect(),
        check: ZEROS.to_owned(),
    };
    let mut bytes = serde_json::to_vec(&header).map_err(|e| Error::encode(path.display(), e))?;
    bytes.push(b'\n');
    for g in [Some(&state.params), Some(&state.m), Some(&state.v), state.ema.as_ref()].into_iter().flatten() {
        put(&mut bytes, g);
    }
    let digits = check_digits(&bytes).ok_or(Error::Internal("a snapshot header without its checksum field"))?;
    let sum = crate::data::fnv1a_bytes_hex([bytes.as_slice()]);
    bytes[digits].copy_from_slice(sum.as_bytes());
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    crate::data::write_atomic(path, &bytes)
}

/// The snapshot at `path` if there is one for `key` (None: missing, or of other inputs). An
/// unreadable file is an error naming it.
pub(crate) fn load(path: &Path, key: &str) -> Result<Option<RunState>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    let bad = |what: &str| Error::bad_file(path, format!("bad training snapshot: {what}"));
    let nl = bytes.iter().position(|&b| b == b'\n').ok_or_else(|| bad("no header"))?;
    let h: Header = serde_json::from_slice(&bytes[..nl]).map_err(|e| bad(&e.to_string()))?;
    if h.key != key {
        return Ok(None);
    }
    let digits = check_digits(&bytes[..nl])
        .filter(|_| h.check.len() == ZEROS.len())
        .ok_or_else(|| bad("no checksum (written by an older fpl): delete it to start the run over"))?;
    let mut zeroed = bytes.clone();
    zeroed[digits].copy_from_slice(ZEROS.as_bytes());
    if crate::data::fnv1a_bytes_hex([zeroed.as_slice()]) != h.check {
        return Err(bad("its checksum does not match (a changed or damaged file): delete it to start the run over"));
    }
    let mut floats = bytes[nl + 1..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    let mut take = || -> Result<Grads> {
        h.lengths
            .iter()
            .map(|&n| {
                let v: Vec<f32> = floats.by_ref().take(n).collect();
                if v.len() == n { Ok(v) } else { Err(bad("truncated")) }
            })
            .collect()
    };
    let (params, m, v) = (take()?, take()?, take()?);
    let ema = if h.has_ema { Some(take()?) } else { None };
    Ok(Some(RunState {
        step: h.step,
        params,
        m,
        v,
        t: h.t,
        ema,
        rng: h.rng,
        losses: h.losses.into_iter().map(|(s, l)| (s, f32::from_bits(l))).collect(),
        acc: f64::from_bits(h.acc),
        acc_n: h.acc_n,
    }))
}

#[cfg(test)]
mod tests {
    use super::{RunState, load, save};

    #[test]
    fn a_snapshot_reads_back_as_written_and_only_for_its_key() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("run.snapshot");
        let g = |x: f32| vec![vec![x, -x, 0.5], vec![x * 2.0]];
        let state = RunState {
            step: 40,
            params: g(1.0),
            m: g(2.0),
            v: g(3.0),
            t: 40,
            ema: Some(g(4.0)),
            rng: [1, 2, 3, u64::MAX],
            losses: vec![(20, 0.5), (40, 0.1)],
            acc: 0.1 + 0.2,
            acc_n: 3,
        };
        assert_eq!(load(&path, "k").unwrap_or_else(|e| panic!("{e}")), None, "no file: none");
        save(&path, "k", &state).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(load(&path, "k").unwrap_or_else(|e| panic!("{e}")), Some(state));
        assert_eq!(load(&path, "other").unwrap_or_else(|e| panic!("{e}")), None, "another run's");
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap_or_else(|e| panic!("{e}"));
        let err = load(&path, "k").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("run.snapshot") && err.contains("checksum"), "{err}");
        // One flipped bit anywhere, weights or header, is refused (it resumed silently).
        let nl = bytes.iter().position(|&b| b == b'\n').unwrap_or(0);
        for at in [bytes.len() - 1, nl + 5, 10] {
            let mut flipped = bytes.clone();
            flipped[at] ^= 0x01;
            std::fs::write(&path, &flipped).unwrap_or_else(|e| panic!("{e}"));
            match load(&path, "k") {
                Err(e) => assert!(e.to_string().contains("run.snapshot"), "{e}"),
                Ok(got) => panic!("byte {at} flipped and the snapshot loaded: {:?}", got.map(|s| s.step)),
            }
        }
    }
}
