//! The preference store's behaviour on torn tails, bad lines and undo.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::collections::HashSet;

use fpl_core::data::{AxisLabel, PairRecord, PreferenceStore, Verdict};

fn pair(a: &str, b: &str, axis: &str, v: Verdict) -> PairRecord {
    PairRecord {
        id: String::new(),
        annotator: "ann".into(),
        a: a.into(),
        b: b.into(),
        started_unix_ms: 1,
        ended_unix_ms: 2,
        labels: vec![AxisLabel { axis: axis.into(), verdict: v, seconds: 1.0, marks: Vec::new() }],
        submission: String::new(),
        content: Vec::new(),
    }
}

/// A valid store line: pair p-000001 by "ann".
const GOOD: &str = r#"{"schema":1,"type":"pair","id":"p-000001","annotator":"ann","a":"e1","b":"e2","started_unix_ms":0,"ended_unix_ms":0,"labels":[{"axis":"speed","verdict":"A","seconds":1.0}]}"#;

#[test]
fn torn_tail_is_reported_skipped_and_kept_aside_before_the_next_append() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let mut s = PreferenceStore::open(&path).unwrap();
    for i in 0..3 {
        s.append_pair(pair(&format!("e{i}"), "e9", "speed", Verdict::A)).unwrap();
    }
    // A crash in the middle of writing the third line leaves half of it.
    let bytes = std::fs::read(&path).unwrap();
    let third = bytes.iter().enumerate().filter(|(_, b)| **b == b'\n').nth(1).unwrap().0 + 1;
    std::fs::write(&path, &bytes[..third + 20]).unwrap();

    let mut s = PreferenceStore::open(&path).unwrap();
    assert_eq!(s.active_pairs().len(), 2, "earlier good lines load");
    assert_eq!(s.problems().len(), 1);
    let p = &s.problems()[0];
    assert!(p.torn && p.line == 3 && p.offset == third as u64, "{p}");

    let new = s.append_pair(pair("e5", "e6", "careful", Verdict::B)).unwrap();
    let reopened = PreferenceStore::open(&path).unwrap();
    assert!(reopened.problems().is_empty(), "the torn fragment was cut before appending: {:?}", reopened.problems());
    let ids: Vec<&str> = reopened.active_pairs().iter().map(|p| p.id.as_str()).collect();
    assert_eq!(ids.len(), 3);
    assert!(ids.contains(&new.id.as_str()));
    let torn = std::fs::read_to_string(dir.path().join("prefs.jsonl.torn")).unwrap();
    assert!(torn.contains(&format!("at byte {third}")), "{torn}");
    assert!(torn.contains(&String::from_utf8_lossy(&bytes[third..third + 20]).to_string()), "the fragment is kept");
}

#[test]
fn bad_lines_are_named_and_the_rest_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let good = GOOD.replace("\"ann\"", "\"x\"");
    let good = good.as_str();
    let newer = good.replace("\"schema\":1", "\"schema\":7");
    let bad_verdict = good.replace("\"verdict\":\"A\"", "\"verdict\":\"C\"").replace("p-000001", "p-000002");
    let blank_axis = good.replace("\"axis\":\"speed\"", "\"axis\":\"   \"").replace("p-000001", "p-000003");
    let later = good.replace("p-000001", "p-000004").replace("\"e2\"", "\"e404\"");
    std::fs::write(&path, format!("{good}\n{newer}\n{bad_verdict}\n{blank_axis}\n{later}\n")).unwrap();
    let s = PreferenceStore::open(&path).unwrap();
    assert_eq!(s.active_pairs().len(), 2);
    let msgs: Vec<String> = s.problems().iter().map(ToString::to_string).collect();
    assert_eq!(msgs.len(), 3, "{msgs:?}");
    assert!(msgs[0].starts_with("line 2") && msgs[0].contains("newer"), "{msgs:?}");
    assert!(msgs[1].starts_with("line 3") && msgs[1].contains("unknown variant"), "{msgs:?}");
    assert!(msgs[2].starts_with("line 4") && msgs[2].contains("empty"), "{msgs:?}");
    let known: HashSet<&str> = ["e1", "e2"].into_iter().collect();
    let unknown = s.unknown_episodes(&known);
    assert_eq!(unknown.len(), 1);
    assert!(unknown[0].contains("prefs.jsonl: line 5") && unknown[0].contains("e404"), "{unknown:?}");
}

#[test]
fn undo_appends_a_retraction() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let mut s = PreferenceStore::open(&path).unwrap();
    let first = s.append_pair(pair("e1", "e2", "speed", Verdict::A)).unwrap();
    let second = s.append_pair(pair("e3", "e4", "speed", Verdict::B)).unwrap();
    let lines_before = std::fs::read_to_string(&path).unwrap().lines().count();
    assert_eq!(s.retract_last("ann").unwrap(), Some(second.id.clone()));
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), lines_before + 1, "undo appends, never edits");
    let s = PreferenceStore::open(&path).unwrap();
    let ids: Vec<&str> = s.active_pairs().iter().map(|p| p.id.as_str()).collect();
    assert_eq!(ids, vec![first.id.as_str()]);
    let err = PreferenceStore::open(&path).unwrap().append_pair(pair("e1", "e2", "", Verdict::A)).unwrap_err();
    assert!(err.to_string().contains("empty"), "{err}");
}

/// Ids stay unique whatever the file holds: an unreadable line in the middle keeps its id, and
/// ids imported out of order are not reused; undoing the new pair retracts it alone.
#[test]
fn ids_are_never_given_twice() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let good = GOOD;
    // Line 2 was p-000002 before a disk error garbled its verdict; line 3 came from elsewhere.
    let garbled = good.replace("p-000001", "p-000002").replace("\"verdict\":\"A\"", "\"verdict\":\"?\"");
    let third = good.replace("p-000001", "p-000009");
    std::fs::write(&path, format!("{good}\n{garbled}\n{third}\n")).unwrap();
    let mut s = PreferenceStore::open(&path).unwrap();
    assert_eq!((s.active_pairs().len(), s.problems().len()), (2, 1));
    let new = s.append_pair(pair("e3", "e4", "speed", Verdict::B)).unwrap();
    assert_eq!(new.id, "p-000010", "above every id in the file, readable or not");
    s.retract_last("ann").unwrap();
    let s = PreferenceStore::open(&path).unwrap();
    let ids: Vec<&str> = s.active_pairs().iter().map(|p| p.id.as_str()).collect();
    assert_eq!(ids, vec!["p-000001", "p-000009"], "the undo took back the new pair only");
    let all: Vec<&str> = s.entries().iter().map(fpl_core::data::StoreEntry::id).collect();
    let unique: HashSet<&str> = all.iter().copied().collect();
    assert_eq!(unique.len(), all.len(), "{all:?}");
    // A garbled line whose id can still be read keeps it taken even when it is the largest.
    let mut lines = std::fs::read_to_string(&path).unwrap();
    lines += &good.replace("p-000001", "p-000050").replace("\"verdict\":\"A\"", "\"verdict\":\"?\"");
    lines.push('\n');
    std::fs::write(&path, lines).unwrap();
    let mut s = PreferenceStore::open(&path).unwrap();
    assert_eq!(s.append_pair(pair("e5", "e6", "speed", Verdict::A)).unwrap().id, "p-000051");
}

/// A complete last record whose newline never reached the disk is kept: it loads, the next append
/// repairs the newline, and nothing goes to `.torn`.
#[test]
fn a_whole_last_record_without_its_newline_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let mut s = PreferenceStore::open(&path).unwrap();
    for i in 0..2 {
        s.append_pair(pair(&format!("e{i}"), "e9", "speed", Verdict::A)).unwrap();
    }
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();

    let mut s = PreferenceStore::open(&path).unwrap();
    assert_eq!((s.active_pairs().len(), s.problems().len()), (2, 0), "{:?}", s.problems());
    let new = s.append_pair(pair("e5", "e6", "careful", Verdict::B)).unwrap();
    assert_eq!(new.id, "p-000003");
    let s = PreferenceStore::open(&path).unwrap();
    assert!(s.problems().is_empty(), "{:?}", s.problems());
    assert_eq!(s.active_pairs().len(), 3);
    assert!(!dir.path().join("prefs.jsonl.torn").exists(), "nothing was quarantined");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(text.ends_with('\n'));
}

/// A submission is stored once however often it is sent: a retry answers with the stored pair.
/// Once undone, the same pair submitted again is a new judgement and is stored.
#[test]
fn a_retried_submission_is_stored_once() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let mut s = PreferenceStore::open(&path).unwrap();
    let mut p = pair("e1", "e2", "speed", Verdict::A);
    p.submission = fpl_core::data::new_submission_id();
    let first = s.append_pair(p.clone()).unwrap();
    // Another writer (a second window) sees the same retry.
    let mut other = PreferenceStore::open(&path).unwrap();
    assert_eq!(other.append_pair(p.clone()).unwrap(), first, "the stored pair, not a new one");
    assert_eq!(s.append_pair(p.clone()).unwrap(), first);
    assert_eq!(PreferenceStore::open(&path).unwrap().entries().len(), 1, "one line on disk");
    s.retract(&first.id, "ann").unwrap();
    let again = s.append_pair(p.clone()).unwrap();
    assert_ne!(again.id, first.id, "after an undo the same submission is a new judgement");
    let s = PreferenceStore::open(&path).unwrap();
    assert_eq!(s.active_pairs().len(), 1);
    assert_ne!(fpl_core::data::new_submission_id(), fpl_core::data::new_submission_id());
}
