//! The preference store survives SIGKILL at random moments, two concurrent writers, and a full
//! disk.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::collections::HashSet;
use std::io::Read as _;
use std::process::{Command, Stdio};
use std::time::Duration;

use fpl_core::data::PreferenceStore;
use fpl_core::rng::Rng;

const WRITER: &str = env!("CARGO_BIN_EXE_store_writer");

fn rounds() -> usize {
    std::env::var("FPL_CRASH_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(50)
}

#[test]
fn every_acknowledged_record_survives_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng::new(2026);
    let mut acked: Vec<String> = Vec::new();
    let (mut torn_seen, mut total_acked) = (0, 0);
    // At least rounds() rounds, and on until the kills have torn a line once per 20 rounds (the
    // repair path itself exercised: 10 times in the 200 rounds of scripts/fuzz.sh), whose rate
    // depends on the machine's load, up to four times as many rounds.
    let wanted = rounds().div_ceil(20);
    let mut round = 0;
    while round < rounds() || (torn_seen < wanted && round < 4 * rounds()) {
        // A new store every 10 rounds, so that no round reads hundreds of megabytes.
        let store_path = dir.path().join(format!("prefs-{}.jsonl", round / 10));
        if round % 10 == 0 {
            total_acked += acked.len();
            acked.clear();
        }
        round += 1;
        let mut child = Command::new(WRITER)
            .args([store_path.to_str().unwrap(), "crash", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        // Kill at a random moment of the appends (after the store is open).
        let mut stdout = child.stdout.take().unwrap();
        let mut first = [0u8; 6];
        stdout.read_exact(&mut first).unwrap();
        assert_eq!(&first, b"ready\n");
        std::thread::sleep(Duration::from_micros(rng.below(20_000) as u64));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        let mut out = String::new();
        stdout.read_to_string(&mut out).unwrap();
        acked.extend(out.lines().map(str::to_owned));

        let store = PreferenceStore::open(&store_path).unwrap();
        let present: HashSet<&str> = store.active_pairs().iter().map(|p| p.id.as_str()).collect();
        for id in &acked {
            assert!(present.contains(id.as_str()), "round {round}: acknowledged record {id} is missing");
        }
        assert!(store.problems().len() <= 1, "round {round}: {:?}", store.problems());
        if let Some(p) = store.problems().first() {
            assert!(p.torn, "round {round}: only a torn last line may fail: {p}");
            torn_seen += 1;
        }
        // Every complete line parses: no line holds parts of two records.
        let text = std::fs::read(&store_path).unwrap();
        let complete = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        for (n, line) in text[..complete].split(|&b| b == b'\n').enumerate().filter(|(_, l)| !l.is_empty()) {
            let v: serde_json::Value =
                serde_json::from_slice(line).unwrap_or_else(|e| panic!("round {round}, line {}: {e}", n + 1));
            assert_eq!(v["schema"], 1);
        }
        let ids: HashSet<&str> = store.entries().iter().map(fpl_core::data::StoreEntry::id).collect();
        assert_eq!(ids.len(), store.entries().len(), "ids are unique");
    }
    total_acked += acked.len();
    assert!(total_acked >= 10, "the writer got records out ({total_acked} acks)");
    assert!(torn_seen >= wanted, "only {torn_seen} torn tails in {round} rounds (wanted {wanted})");
    eprintln!("{round} rounds, {total_acked} acknowledged records, {torn_seen} torn tails seen and repaired");
}

#[test]
fn two_concurrent_writers_never_interleave() {
    let dir = tempfile::tempdir().unwrap();
    let store_path = dir.path().join("prefs.jsonl");
    let spawn = |who: &str| {
        Command::new(WRITER).args([store_path.to_str().unwrap(), who, "150"]).stdout(Stdio::piped()).spawn().unwrap()
    };
    let (a, b) = (spawn("alice"), spawn("bob"));
    let out_a = a.wait_with_output().unwrap();
    let out_b = b.wait_with_output().unwrap();
    assert!(out_a.status.success() && out_b.status.success());
    let store = PreferenceStore::open(&store_path).unwrap();
    assert!(store.problems().is_empty(), "{:?}", store.problems());
    let pairs = store.active_pairs();
    assert_eq!(pairs.len(), 300);
    assert_eq!(pairs.iter().filter(|p| p.annotator == "alice").count(), 150);
    let ids: HashSet<&str> = pairs.iter().map(|p| p.id.as_str()).collect();
    assert_eq!(ids.len(), 300, "ids are unique across writers");
    for out in [&out_a.stdout, &out_b.stdout] {
        for id in String::from_utf8_lossy(out).lines().filter(|l| *l != "ready") {
            assert!(ids.contains(id), "acknowledged {id} is in the store");
        }
    }
}

/// A disk that fills up mid-session (a file-size limit, `ulimit -f`, with SIGXFSZ ignored so that
/// writes fail with EFBIG as on a full disk): the writer stops with an error naming the store,
/// every label acknowledged before is still there, and once there is room the store appends again.
#[test]
fn a_full_disk_is_a_clear_error_and_the_store_keeps_every_earlier_label() {
    let dir = tempfile::tempdir().unwrap();
    let store_path = dir.path().join("prefs.jsonl");
    let run = |limit_kb: usize| {
        let script = format!("trap '' XFSZ; ulimit -f {limit_kb}; exec \"$0\" \"$1\" full 0");
        Command::new("bash").args(["-c", &script, WRITER, store_path.to_str().unwrap()]).output().unwrap()
    };
    let mut acked: Vec<String> = Vec::new();
    for limit in [64, 64, 200] {
        let out = run(limit);
        assert!(!out.status.success(), "the writer cannot go on past the limit");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("prefs.jsonl") && err.contains("too large"), "a clear error: {err}");
        acked.extend(String::from_utf8_lossy(&out.stdout).lines().filter(|l| *l != "ready").map(str::to_owned));
        let store = PreferenceStore::open(&store_path).unwrap();
        let present: HashSet<&str> = store.active_pairs().iter().map(|p| p.id.as_str()).collect();
        for id in &acked {
            assert!(present.contains(id.as_str()), "limit {limit} kB: acknowledged {id} is missing");
        }
    }
    assert!(acked.len() >= 3, "records were written before the disk filled ({})", acked.len());
    let mut store = PreferenceStore::open(&store_path).unwrap();
    let before = store.active_pairs().len();
    let out = Command::new(WRITER).args([store_path.to_str().unwrap(), "after", "3"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    store = PreferenceStore::open(&store_path).unwrap();
    assert_eq!(store.active_pairs().len(), before + 3, "with room again, the store appends");
}
