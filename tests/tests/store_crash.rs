//! The preference store survives SIGKILL at random moments and two concurrent writers.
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
    let store_path = dir.path().join("prefs.jsonl");
    let mut rng = Rng::new(2026);
    let mut acked: Vec<String> = Vec::new();
    let mut torn_seen = 0;
    for round in 0..rounds() {
        let mut child = Command::new(WRITER)
            .args([store_path.to_str().unwrap(), "crash", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(10 + rng.below(60) as u64));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        let mut out = String::new();
        child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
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
    assert!(acked.len() >= 10, "the writer got records out ({} acks)", acked.len());
    eprintln!("{} rounds, {} acknowledged records, {torn_seen} torn tails seen and repaired", rounds(), acked.len());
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
        for id in String::from_utf8_lossy(out).lines() {
            assert!(ids.contains(id), "acknowledged {id} is in the store");
        }
    }
}
