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
        other @ (Outcome::Square { .. } | Outcome::Unknown) => panic!("not a rearrangement outcome: {other:?}"),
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

/// Where an object ends: in its own compartment, in the other object's, or elsewhere.
fn ends_in(ep: &Episode, object: &str) -> &'static str {
    let p = object_xyz(ep, ep.meta.len, object).map(f64::from);
    let inside = |r: [[f64; 2]; 2]| p[0] > r[0][0] && p[0] < r[0][1] && p[1] > r[1][0] && p[1] < r[1][1] && p[2] < 0.9;
    let own = usize::from(object != "bread");
    if inside(ObjectRearrangement::region(own)) {
        "own"
    } else if inside(ObjectRearrangement::region(1 - own)) {
        "other"
    } else {
        "elsewhere"
    }
}

#[test]
fn each_handling_ends_where_it_says_and_records_its_events() {
    use fpl_core::sim::expert::Handling;
    for (k, handling) in
        [Handling::DropInTransit, Handling::OtherCompartment, Handling::PutBack].into_iter().enumerate()
    {
        let mut plan = RearrangePlan::careful_canonical();
        plan.handling = [handling, Handling::Place];
        let ep = scripted(plan, 10 + k as u64);
        let o = outcome(&ep);
        let bread: Vec<_> = ep.meta.events.iter().filter(|e| e.object == "bread").collect();
        assert!(bread.iter().any(|e| e.kind == EventKind::Grasped), "{handling:?}: {bread:?}");
        let release = bread.iter().rev().find(|e| e.kind == EventKind::Released).expect("a release");
        assert!(!o.bread_placed && o.can_placed, "{handling:?}: only the can is placed: {o:?}");
        assert!(!bread.iter().any(|e| e.kind == EventKind::EnteredTarget), "{handling:?}: {bread:?}");
        assert!(!ep.meta.success);
        let h = f64::from(release.height_m.unwrap());
        match handling {
            Handling::DropInTransit => {
                assert!(h >= DROP_HEIGHT_M, "let go at carry height: {h}");
                assert_eq!(ends_in(&ep, "bread"), "elsewhere");
            }
            Handling::OtherCompartment => assert_eq!(ends_in(&ep, "bread"), "other"),
            Handling::PutBack => {
                assert!(h < DROP_HEIGHT_M, "set down gently: {h}");
                let (start, end) = (object_xyz(&ep, 0, "bread"), object_xyz(&ep, ep.meta.len, "bread"));
                let moved = ((start[0] - end[0]).powi(2) + (start[1] - end[1]).powi(2)).sqrt();
                assert!(moved < 0.05, "back where it was picked up: moved {moved} m");
            }
            Handling::Place => unreachable!(),
        }
    }
}

#[test]
fn the_demo_mix_draws_each_handling_at_its_rate() {
    use fpl_core::sim::expert::Handling;
    // 300 demos' plans, as `fpl demos` draws them (600 object handlings).
    let mut counts = std::collections::HashMap::new();
    for i in 0..300 {
        let mut rng = Rng::derive(fpl_core::sim::demo_seed(0, i), 1);
        let plan = RearrangePlan::sample_mix(&mut rng, fpl_core::sim::expert::DemoMix::Handling);
        for h in plan.handling {
            *counts.entry(h).or_insert(0usize) += 1;
        }
    }
    for (h, rate) in [
        (Handling::DropInTransit, 0.15),
        (Handling::OtherCompartment, 0.10),
        (Handling::PutBack, 0.05),
        (Handling::Place, 0.70),
    ] {
        let got = counts.get(&h).copied().unwrap_or(0) as f64 / 600.0;
        // Three standard errors of a share of 600.
        let tol = 3.0 * (rate * (1.0 - rate) / 600.0f64).sqrt();
        assert!((got - rate).abs() <= tol, "{h:?}: {got:.3} of object handlings, expected {rate} +/- {tol:.3}");
    }
}
