//! Object Rearrangement in real MuJoCo physics: strict success, wrong order, drops, and event steps
//! checked against the saved observations.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Episode, EventKind, Outcome, Source, TaskKind};
use fpl_core::rng::Rng;
use fpl_core::sim::expert::{Expert, RearrangeExpert, RearrangePlan};
use fpl_core::sim::rearrange::{BIN_FLOOR_Z, DROP_HEIGHT_M, ObjectRearrangement};
use fpl_core::sim::{generate_demos, make_task, run_episode};

fn scripted(plan: RearrangePlan, seed: u64) -> Episode {
    let mut task = make_task(TaskKind::ObjectRearrangement).unwrap();
    let mut expert = RearrangeExpert::new(plan, Rng::new(seed));
    let rec = run_episode(task.as_mut(), seed, 900, |t, _| expert.act(t));
    rec.finish(task.as_ref(), "t".into(), Source::Demo, seed)
}

fn outcome(ep: &Episode) -> fpl_core::data::RearrangeOutcome {
    match ep.meta.outcome {
        Outcome::Rearrangement(o) => o,
        other @ Outcome::Square { .. } => panic!("not a rearrangement outcome: {other:?}"),
    }
}

/// Bread is observation slice 0..3, can 10..13, the grip point 20..23.
fn object_xyz(ep: &Episode, t: usize, object: &str) -> [f32; 3] {
    let o = ep.obs(t);
    let at = if object == "bread" { 0 } else { 10 };
    [o[at], o[at + 1], o[at + 2]]
}

#[test]
fn careful_canonical_episode_is_a_strict_success() {
    let ep = scripted(RearrangePlan::careful_canonical(), 1);
    let o = outcome(&ep);
    assert!(o.bread_placed && o.can_placed, "{o:?}");
    assert_eq!((o.order, o.bread_drop, o.can_drop), (1, 1, 1));
    assert!(ep.meta.success);
}

#[test]
fn reversed_order_or_a_high_drop_is_not_a_success() {
    let mut reversed = RearrangePlan::careful_canonical();
    reversed.order = [1, 0];
    let ep = scripted(reversed, 2);
    let o = outcome(&ep);
    assert!(o.bread_placed && o.can_placed, "both placed: {o:?}");
    assert_eq!(o.order, -1);
    assert!(!ep.meta.success);

    let mut dropped = RearrangePlan::careful_canonical();
    dropped.release_h_m[1] = 0.19;
    let ep = scripted(dropped, 3);
    let o = outcome(&ep);
    assert!(o.can_placed, "a dropped can still lands in its compartment: {o:?}");
    assert_eq!((o.order, o.bread_drop, o.can_drop), (1, 1, -1));
    assert!(!ep.meta.success);
}

#[test]
fn events_match_the_saved_observations() {
    let mut plan = RearrangePlan::careful_canonical();
    plan.miss_first_grasp = [true, false];
    let ep = scripted(plan, 4);
    let grasps: Vec<_> = ep.meta.events.iter().filter(|e| e.kind == EventKind::Grasped).collect();
    assert_eq!(grasps.len(), 2, "the missed first grasp is retried: {:?}", ep.meta.events);
    for e in &ep.meta.events {
        let s = e.step;
        assert!(s >= 1 && s <= ep.meta.len);
        let before = ep.obs(s - 1);
        let hand_before = [before[20], before[21], before[22]];
        match e.kind {
            EventKind::Grasped => {
                let p = object_xyz(&ep, s - 1, &e.object);
                for i in 0..3 {
                    assert!((p[i] - hand_before[i]).abs() < 0.025, "{e}: object {p:?} vs hand {hand_before:?}");
                }
            }
            EventKind::Released => {
                let h = e.height_m.unwrap();
                assert!(
                    (f64::from(hand_before[2]) - BIN_FLOOR_Z - f64::from(h)).abs() < 1e-5,
                    "{e} vs hand z {}",
                    hand_before[2]
                );
            }
            EventKind::EnteredTarget => {
                let r = ObjectRearrangement::region(usize::from(e.object != "bread"));
                let inside = |p: [f32; 3]| {
                    let p = p.map(f64::from);
                    p[0] > r[0][0] && p[0] < r[0][1] && p[1] > r[1][0] && p[1] < r[1][1] && p[2] > 0.8 && p[2] < 0.9
                };
                assert!(inside(object_xyz(&ep, s, &e.object)), "{e}: in its compartment at step {s}");
                let released_before =
                    ep.meta.events.iter().any(|r| r.kind == EventKind::Released && r.object == e.object && r.step <= s);
                assert!(released_before, "{e}: placed only after a release");
            }
            EventKind::OnPeg => panic!("no pegs here"),
        }
    }
}

#[test]
fn demo_mix_has_orders_counts_and_about_thirty_percent_drops() {
    let demos = generate_demos(TaskKind::ObjectRearrangement, 60, 7, &|_| {}).unwrap();
    let releases: Vec<f32> = demos
        .iter()
        .flat_map(|e| e.meta.events.iter())
        .filter(|e| e.kind == EventKind::Released)
        .filter_map(|e| e.height_m)
        .collect();
    let drops = releases.iter().filter(|&&h| f64::from(h) >= DROP_HEIGHT_M).count();
    let frac = drops as f64 / releases.len() as f64;
    assert!((0.15..0.45).contains(&frac), "{drops}/{} releases are drops", releases.len());
    let modes: std::collections::BTreeSet<&str> = demos.iter().map(|e| e.meta.mode.as_str()).collect();
    assert_eq!(modes.len(), 4, "every order x count appears: {modes:?}");
    assert!(demos.iter().any(|e| e.meta.success) && demos.iter().any(|e| !e.meta.success));
}
