//! Rerun: entities logged to an .rrd file are read back by the SDK's own decoder.
#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::record::{Recorder, read_rrd};

#[test]
fn logged_entities_round_trip_through_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("smoke.rrd");
    let rec = Recorder::to_file(&path).unwrap();
    for step in 0..5 {
        rec.set_step(step);
        rec.body_box("world/nut", [0.1, 0.0, 0.83 + step as f32 * 0.01], [0.0, 0.0, 0.0, 1.0], [0.04, 0.04, 0.01])
            .unwrap();
        rec.scalar("reward/speed", f64::from(step as i32) * 0.5).unwrap();
    }
    rec.finish().unwrap();

    let summary = read_rrd(&path).unwrap();
    assert_eq!(summary.rows_per_entity.get("/world/nut"), Some(&5), "{summary:?}");
    assert_eq!(summary.rows_per_entity.get("/reward/speed"), Some(&5), "{summary:?}");
}

#[test]
fn a_file_that_is_not_rrd_is_refused_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bogus.rrd");
    std::fs::write(&path, b"this is not a rerun file").unwrap();
    let err = read_rrd(&path).unwrap_err();
    assert!(err.to_string().contains("bogus.rrd"), "{err}");
}
