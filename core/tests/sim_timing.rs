//! The scripted experts' timing varies per demo (issue 48): on 100 demos of each task, every
//! event that at least 20 demos have happens over an interquartile range of at least 10 steps
//! (before the variation, Object Rearrangement's were 0: its phases had fixed lengths), while
//! each mode's intended and task success rates stay within 10 points of the fixed-timing experts'
//! on the same seed (`fpl demos --n 100 --seed 7` at 462a645, in the table below).
#![allow(clippy::unwrap_used, reason = "tests")]

use fpl_core::data::TaskKind;
use fpl_core::sim::expert::DemoMix;
use fpl_core::sim::{event_steps, generate_demos_mix, summarize};

/// (mode, intended %, task success %) of the fixed-timing experts, seed 7, 100 demos.
const BEFORE_SQUARE: &[(&str, f64, f64)] = &[("left", 100.0, 0.0), ("right", 100.0, 100.0)];
const BEFORE_REARRANGE: &[(&str, f64, f64)] =
    &[("bread x1", 100.0, 0.0), ("bread>can x2", 100.0, 19.2), ("can x1", 100.0, 0.0), ("can>bread x2", 100.0, 0.0)];

fn check(kind: TaskKind, before: &[(&str, f64, f64)]) {
    let demos = generate_demos_mix(kind, 100, 7, DemoMix::Handling, &|_| {}).unwrap();
    for e in event_steps(&demos).iter().filter(|e| e.count >= 20) {
        let iqr = e.q75 - e.q25;
        assert!(iqr >= 10, "{kind}: {} happens within {iqr} steps in half the demos: {e:?}", e.event);
    }
    let s = summarize(&demos);
    for &(mode, intended, success) in before {
        let m = s.modes.iter().find(|m| m.mode == mode).unwrap_or_else(|| panic!("{kind}: no mode {mode}"));
        let pct = |k: usize| 100.0 * k as f64 / m.count as f64;
        assert!((pct(m.intended_ok) - intended).abs() <= 10.0, "{kind} {mode}: intended {:.1}%", pct(m.intended_ok));
        assert!((pct(m.task_success) - success).abs() <= 10.0, "{kind} {mode}: success {:.1}%", pct(m.task_success));
    }
}

#[test]
fn bimodal_square_events_are_spread_and_modes_succeed_as_before() {
    check(TaskKind::BimodalSquare, BEFORE_SQUARE);
}

#[test]
fn rearrangement_events_are_spread_and_modes_succeed_as_before() {
    check(TaskKind::ObjectRearrangement, BEFORE_REARRANGE);
}
