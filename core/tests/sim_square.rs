//! Bimodal Square in real MuJoCo physics: outcomes, determinism, grasp quality, demo distribution.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Episode, EventKind, Outcome, Peg, Source, TaskKind, encode_episode};
use fpl_core::rng::Rng;
use fpl_core::sim::expert::{Expert, SquareExpert, SquarePlan};
use fpl_core::sim::square::{BimodalSquare, PEG_LEFT_XY, PEG_RIGHT_XY};
use fpl_core::sim::{Task, generate_demos, make_task, one_demo, run_episode};

fn scripted(kind: TaskKind, plan: SquarePlan, seed: u64) -> Episode {
    let mut task = make_task(kind).unwrap();
    let mut expert = SquareExpert::new(plan, Rng::new(seed));
    let rec = run_episode(task.as_mut(), seed, 600, |t, _| expert.act(t));
    rec.finish(task.as_ref(), "t".into(), Source::Demo, seed)
}

fn plan(peg: Peg, sf: f64) -> SquarePlan {
    SquarePlan { peg, speed_factor: sf, jitter_m: 0.08, peg_offset_m: [0.0, 0.0] }
}

#[test]
fn same_seed_gives_identical_bytes_and_different_seeds_differ() {
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let a = encode_episode(&one_demo(task.as_mut(), 11, "demo-a".into())).unwrap();
    let b = encode_episode(&one_demo(task.as_mut(), 11, "demo-a".into())).unwrap();
    assert_eq!(a, b, "same seed must give the same episode bytes");
    let (x1, y1, _) = BimodalSquare::initial_nut(11);
    let (x2, y2, _) = BimodalSquare::initial_nut(12);
    assert!((x1 - x2).abs() + (y1 - y2).abs() > 1e-3);
    let o1 = task.reset(11);
    let o2 = task.reset(12);
    assert_ne!(&o1[0..2], &o2[0..2], "different seeds must start the nut elsewhere");
}

#[test]
fn right_peg_demo_succeeds_left_peg_demo_does_not_inverted_counts_left() {
    let right = scripted(TaskKind::BimodalSquare, plan(Peg::Right, 3.5), 1);
    assert_eq!(right.meta.outcome, Outcome::Square { peg: Peg::Right });
    assert!(right.meta.success);
    let final_nut = right.obs(right.meta.len);
    assert!((f64::from(final_nut[0]) - PEG_RIGHT_XY[0]).abs() < 0.03);
    assert!((f64::from(final_nut[1]) - PEG_RIGHT_XY[1]).abs() < 0.03);
    assert!(final_nut[2] < 0.86, "the nut slid down the peg (z = {})", final_nut[2]);
    assert!(right.meta.events.iter().any(|e| e.kind == EventKind::OnPeg && e.object == "right"));

    let left = scripted(TaskKind::BimodalSquare, plan(Peg::Left, 1.5), 2);
    assert_eq!(left.meta.outcome, Outcome::Square { peg: Peg::Left });
    assert!(!left.meta.success, "the left peg is not a success of the normal task");

    let inverted = scripted(TaskKind::BimodalSquareInverted, plan(Peg::Left, 1.5), 2);
    assert_eq!(inverted.meta.outcome, Outcome::Square { peg: Peg::Left });
    assert!(inverted.meta.success, "the left peg is the success of the inverted task");
    assert!(inverted.meta.first_success_step.is_some());
}

#[test]
fn nut_released_beside_a_peg_is_on_no_peg() {
    let mut p = plan(Peg::Right, 3.0);
    p.peg_offset_m = [0.0, -0.075];
    let ep = scripted(TaskKind::BimodalSquare, p, 3);
    assert_eq!(ep.meta.outcome, Outcome::Square { peg: Peg::None });
    assert!(!ep.meta.success);
    let nut = ep.obs(ep.meta.len);
    assert!(nut[2] < 0.85, "the released nut fell to the table (z = {})", nut[2]);
}

#[test]
fn nut_on_the_peg_top_is_not_on_the_peg() {
    let mut task = BimodalSquare::new(TaskKind::BimodalSquare).unwrap();
    task.reset(4);
    // Resting on the peg top, not slid down: the outcome query must not count it.
    task.world_mut().place_free_body("nut", [PEG_RIGHT_XY[0], PEG_RIGHT_XY[1], 0.961], 0.0).unwrap();
    assert_eq!(task.outcome(), Outcome::Square { peg: Peg::None });
    assert!(!task.success());
    // Settled at the bottom of the peg it counts.
    task.world_mut().place_free_body("nut", [PEG_LEFT_XY[0], PEG_LEFT_XY[1], 0.83], 0.0).unwrap();
    assert_eq!(task.outcome(), Outcome::Square { peg: Peg::Left });
    // A release off-centre onto the peg top never becomes a success.
    let mut p = plan(Peg::Right, 3.0);
    p.peg_offset_m = [0.026, 0.0];
    let ep = scripted(TaskKind::BimodalSquare, p, 5);
    assert!(!ep.meta.success, "an off-centre release must not slide down: {:?}", ep.meta.outcome);
}

#[test]
fn grasped_nut_stays_within_a_centimetre_during_a_fast_transit() {
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let mut expert = SquareExpert::new(SquarePlan { jitter_m: 0.12, ..plan(Peg::Left, 1.0) }, Rng::new(6));
    let mut grasp_offset: Option<[f64; 3]> = None;
    let mut max_dev: f64 = 0.0;
    let mut held_steps = 0;
    let mut max_speed: f64 = 0.0;
    let mut last_hand = [0.0; 3];
    let rec = run_episode(task.as_mut(), 6, 600, |t, _| {
        let h = t.hand_pos();
        if t.held_object() == Some("nut") {
            let n = t.object_pos("nut").unwrap();
            let rel = [n[0] - h[0], n[1] - h[1], n[2] - h[2]];
            let g = *grasp_offset.get_or_insert(rel);
            let dev = ((rel[0] - g[0]).powi(2) + (rel[1] - g[1]).powi(2) + (rel[2] - g[2]).powi(2)).sqrt();
            max_dev = max_dev.max(dev);
            held_steps += 1;
            let v = ((h[0] - last_hand[0]).powi(2) + (h[1] - last_hand[1]).powi(2) + (h[2] - last_hand[2]).powi(2))
                .sqrt()
                * 20.0;
            max_speed = max_speed.max(v);
        }
        last_hand = h;
        expert.act(t)
    });
    let ep = rec.finish(task.as_ref(), "t".into(), Source::Demo, 6);
    assert!(held_steps > 50, "the nut was carried ({held_steps} steps)");
    assert!(max_speed > 0.2, "the transit was fast ({max_speed:.2} m/s)");
    assert!(max_dev < 0.01, "the nut moved {max_dev:.4} m relative to the gripper while held");
    assert_eq!(ep.meta.outcome, Outcome::Square { peg: Peg::Left });
}

#[test]
fn demo_distribution_has_the_compositionality_gap() {
    let demos = generate_demos(TaskKind::BimodalSquare, 200, 0, &|_| {}).unwrap();
    let intended =
        demos.iter().filter(|e| matches!(e.meta.outcome, Outcome::Square { peg } if peg.name() == e.meta.mode)).count();
    assert!(intended >= 190, "{intended}/200 demos reached their intended peg (need >= 95%)");
    let mut left: Vec<usize> = demos.iter().filter(|e| e.meta.mode == "left").map(|e| e.meta.len).collect();
    let right: Vec<usize> = demos.iter().filter(|e| e.meta.mode == "right").map(|e| e.meta.len).collect();
    assert!(
        left.len() > 60 && right.len() > 60,
        "both pegs are represented: {} left, {} right",
        left.len(),
        right.len()
    );
    left.sort_unstable();
    let fast_quartile = left[left.len() / 4];
    let slowest_fast = right.iter().min().copied().unwrap_or(0);
    assert!(
        slowest_fast > fast_quartile,
        "every right-peg demo ({slowest_fast}+ steps) is slower than the fastest quarter of left-peg demos (<= {fast_quartile})"
    );
    // Length about 90 * sf + 118 to the first step on the peg (the reference collector's schedule),
    // plus the 20 steps the expert then holds so the settled nut is seen; since issue 48 each
    // demo's own pace and its phases' noise spread it (no clock), and the slowest still settle
    // the nut within the 500-step horizon.
    let residual: Vec<f64> = demos
        .iter()
        .map(|e| {
            let sf = e.meta.expert.as_ref().and_then(|v| v["speed_factor"].as_f64()).unwrap();
            e.meta.len as f64 - (90.0 * sf + 138.0)
        })
        .collect();
    let n = residual.len() as f64;
    let mean = residual.iter().sum::<f64>() / n;
    let sd = (residual.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 30.0 && sd > 10.0, "length - (90*sf+138): mean {mean:.1}, sd {sd:.1}");
    assert!(demos.iter().all(|e| e.meta.len <= 495), "a demo ran past the horizon's reach");
}
