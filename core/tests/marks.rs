//! Marks ("this is where it happened") travel with their label: through the store and its undo,
//! the CSV, the FPL layout (in our pair.json; the reference's preference.json has no place for
//! them) and the training data; a label without marks is written as before.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{AxisLabel, Mark, PairRecord, PreferenceStore, Side, Verdict};

fn marked_pair() -> PairRecord {
    let marks = vec![Mark { side: Side::A, step: 123, end: None }, Mark { side: Side::B, step: 40, end: Some(52) }];
    PairRecord {
        id: String::new(),
        annotator: "ann".into(),
        a: "e1".into(),
        b: "e2".into(),
        started_unix_ms: 1,
        ended_unix_ms: 2,
        labels: vec![
            AxisLabel { axis: "bread placed".into(), verdict: Verdict::A, seconds: 2.0, marks },
            AxisLabel { axis: "speed".into(), verdict: Verdict::B, seconds: 1.0, marks: Vec::new() },
        ],
        submission: String::new(),
        content: Vec::new(),
    }
}

#[test]
fn marks_round_trip_through_the_store_and_leave_with_an_undo() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prefs.jsonl");
    let mut s = PreferenceStore::open(&path).unwrap();
    let stored = s.append_pair(marked_pair()).unwrap();
    let line = std::fs::read_to_string(&path).unwrap();
    assert!(line.contains(r#""marks":[{"side":"a","step":123},{"side":"b","step":40,"end":52}]"#), "{line}");
    // The unmarked label is written as labels were before marks existed.
    assert!(line.contains(r#"{"axis":"speed","verdict":"B","seconds":1.0}"#), "{line}");
    let s2 = PreferenceStore::open(&path).unwrap();
    assert_eq!(s2.active_pairs()[0].labels, marked_pair().labels);

    s.retract(&stored.id, "ann").unwrap();
    let s3 = PreferenceStore::open(&path).unwrap();
    assert!(s3.active_pairs().is_empty(), "the undo retracts the label with its marks");
}

#[test]
fn marks_round_trip_through_the_fpl_layout_and_show_in_the_csv() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = marked_pair();
    p.id = "p-000001".into();
    fpl_core::data::export_fpl_layout(&[&p], dir.path()).unwrap();
    let reference = std::fs::read_to_string(dir.path().join("p-000001/preference.json")).unwrap();
    assert!(!reference.contains("marks"), "the reference's file stays as the reference reads it: {reference}");
    let back = fpl_core::data::import_fpl_layout(dir.path()).unwrap();
    let mut want = p.labels.clone();
    want.sort_by(|a, b| a.axis.cmp(&b.axis));
    assert_eq!(back[0].labels, want);

    let tasks = |id: &str| if id == "e1" { "put the bread away".to_owned() } else { String::new() };
    let csv = fpl_core::data::export_csv(&[&p], &tasks).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), "pair,a,b,axis,verdict,annotator,seconds,marks,task_a,task_b");
    assert_eq!(lines.next().unwrap(), "p-000001,e1,e2,bread placed,A,ann,2.000,a:123 b:40-52,put the bread away,");
    assert_eq!(lines.next().unwrap(), "p-000001,e1,e2,speed,B,ann,1.000,,put the bread away,");
}

#[test]
fn a_mark_outside_its_episode_or_a_reversed_span_is_a_problem() {
    let m = |step, end| Mark { side: Side::A, step, end };
    assert_eq!(m(0, None).problem("e1", 100), None);
    assert_eq!(m(40, Some(100)).problem("e1", 100), None);
    assert!(m(101, None).problem("e1", 100).unwrap().contains("episode 'e1' (steps 0..=100)"));
    assert!(m(90, Some(101)).problem("e1", 100).is_some());
    assert!(m(50, Some(40)).problem("e1", 100).is_some());
}
