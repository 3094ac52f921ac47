//! The policy's building blocks against hand-worked values: the flow-time distribution, the
//! chunk layout and normalisation round trip, the evaluation metrics, and the grip-point offset
//! each task's observation layout puts where the policy expects it.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{EpisodeMeta, Outcome, Peg, Source, TaskKind};
use fpl_core::eval::metrics;
use fpl_core::policy::{EpisodeCond, Inputs, PolicyData, grip_timer, sample_time};
use fpl_core::rng::Rng;
use fpl_core::sim::{generate_demos, task_info};

#[test]
fn flow_time_follows_the_scaled_beta() {
    // t = 0.999 * Beta(1.5, 1) + 0.001: mean 0.999 * 1.5 / 2.5 + 0.001 = 0.6004;
    // P(t < 0.5) = ((0.5 - 0.001) / 0.999)^1.5 = 0.3531.
    let mut rng = Rng::new(3);
    let ts: Vec<f64> = (0..200_000).map(|_| f64::from(sample_time(&mut rng))).collect();
    let mean = ts.iter().sum::<f64>() / ts.len() as f64;
    let below = ts.iter().filter(|t| **t < 0.5).count() as f64 / ts.len() as f64;
    assert!((mean - 0.6004).abs() < 0.003, "mean {mean}");
    assert!((below - 0.3531).abs() < 0.004, "P(t<0.5) {below}");
    assert!(ts.iter().all(|t| (0.001..=1.0).contains(t)));
}

#[test]
fn grip_offset_matches_every_observation_layout() {
    for kind in [TaskKind::BimodalSquare, TaskKind::ObjectRearrangement] {
        let info = task_info(kind).unwrap();
        let mut at = 0;
        let mut found = None;
        let mut relative = Vec::new();
        for (name, n) in info.obs_layout {
            if *name == "grip point position" {
                found = Some(at);
            }
            if name.ends_with("position relative to the grip point") {
                relative.push(at);
            }
            at += n;
        }
        assert_eq!(found, kind.grip_obs_offset(), "{kind}");
        assert_eq!(relative, kind.grip_relative_obs_offsets(), "{kind}");
    }
}

#[test]
fn chunks_are_relative_to_the_grip_point_and_round_trip() {
    let eps = generate_demos(TaskKind::BimodalSquare, 2, 5, &|_| {}).unwrap();
    let cond: Vec<EpisodeCond> = (0..2).map(|i| EpisodeCond { per_step: vec![vec![i as f32]], weight: 1.0 }).collect();
    let data = PolicyData::build(&eps, &cond, TaskKind::BimodalSquare, 2, 16, 1, &Inputs::default()).unwrap();
    assert_eq!(data.n, eps[0].meta.len + eps[1].meta.len);
    // Each frame: 23 observation values, then the nut's (x, y) from the left and the right peg.
    assert_eq!((data.obs_width, data.chunk_width), (54, 64));
    // Sample t of episode 0: un-normalising its chunk with obs(t) gives back actions t..t+15,
    // the last action repeated past the end.
    let e = &eps[0];
    let len = e.meta.len;
    for t in [0, 7, len - 3] {
        let x = &data.chunks[t * 64..(t + 1) * 64];
        let acts = data.norm.chunk_to_actions(x, e.obs(t), 4);
        for (j, a) in acts.iter().enumerate() {
            let want = e.action((t + j).min(len - 1));
            for d in 0..4 {
                assert!((a[d] - want[d]).abs() < 1e-4, "t {t} j {j} d {d}: {} vs {}", a[d], want[d]);
            }
        }
        // The input is obs(t-1) then obs(t), standardised (the first frame repeated before the start).
        let o = &data.obs[t * 54..(t + 1) * 54];
        let n = &data.norm;
        for d in 0..23 {
            assert!((o[d] * n.obs_std[d] + n.obs_mean[d] - e.obs(t.saturating_sub(1))[d]).abs() < 1e-4);
            assert!((o[27 + d] * n.obs_std[d] + n.obs_mean[d] - e.obs(t)[d]).abs() < 1e-4);
        }
        let right = 27 + 26;
        let dy = o[right] * n.obs_std[26] + n.obs_mean[26];
        assert!((dy - (e.obs(t)[1] - fpl_core::sim::PEG_RIGHT_XY[1] as f32)).abs() < 1e-4, "nut y from the right peg");
    }
    assert!((data.cond[len] - 1.0).abs() < 1e-6, "episode 1's conditioning starts after episode 0's samples");
    let bad = PolicyData::build(&eps, &cond, TaskKind::BimodalSquare, 2, 16, 2, &Inputs::default());
    let Err(err) = bad else { panic!("a 1-D conditioning passed as 2-D was accepted") };
    assert!(err.to_string().contains("not 2-D"), "{err}");
}

fn meta(first: Option<usize>, outcome: Outcome, on: Option<(usize, &str)>) -> EpisodeMeta {
    let events = on
        .map(|(step, peg)| fpl_core::data::Event {
            step,
            kind: fpl_core::data::EventKind::OnPeg,
            object: peg.into(),
            height_m: None,
        })
        .into_iter()
        .collect();
    EpisodeMeta {
        len: 500,
        obs_dim: 23,
        action_dim: 4,
        n_bodies: 1,
        success: first.is_some(),
        outcome,
        first_success_step: first,
        events,
        ..EpisodeMeta::new("e".into(), TaskKind::BimodalSquare, Source::Rollout)
    }
}

#[test]
fn metrics_follow_the_paper_definitions() {
    let right = Outcome::Square { peg: Peg::Right };
    let left = Outcome::Square { peg: Peg::Left };
    let eps = [
        meta(Some(100), right, Some((100, "right"))),
        meta(Some(150), right, Some((150, "right"))),
        meta(None, left, Some((300, "left"))),
        meta(None, Outcome::Square { peg: Peg::None }, None),
    ];
    let m = metrics(&eps);
    assert!((m.success - 0.5).abs() < 1e-12);
    assert_eq!(m.t1s, Some(125.0));
    // Mean over all rollouts of 300 / first-success step: (3 + 2 + 0 + 0) / 4.
    assert!((m.throughput - 1.25).abs() < 1e-12, "{}", m.throughput);
    assert_eq!((m.peg_left, m.peg_right, m.peg_none), (1, 2, 1));
    assert_eq!((m.t_on_left, m.t_on_right), (Some(300.0), Some(125.0)));
    let none = metrics(&eps[3..]);
    assert_eq!((none.success, none.t1s, none.throughput.to_bits()), (0.0, None, 0f64.to_bits()));
}

#[test]
fn a_perturbed_hand_keeps_the_demo_targets_and_the_objects_in_place() {
    let eps = generate_demos(TaskKind::BimodalSquare, 1, 5, &|_| {}).unwrap();
    let cond = vec![EpisodeCond { per_step: vec![vec![]], weight: 1.0 }];
    let data = PolicyData::build(&eps, &cond, TaskKind::BimodalSquare, 2, 16, 0, &Inputs::default()).unwrap();
    let n = &data.norm;
    let t = 40;
    assert_eq!(data.held[t], None, "the nut is not yet held at step {t}");
    let w = n.obs_mean.len();
    let mut o = data.obs[t * 2 * w..(t + 1) * 2 * w].to_vec();
    let mut c = data.chunks[t * 64..(t + 1) * 64].to_vec();
    let delta = [0.02, -0.01, 0.005];
    fpl_core::policy::perturb_hand(n, &mut o, &mut c, 4, delta, None);
    let un = |v: &[f32], d: usize| v[w + d] * n.obs_std[d] + n.obs_mean[d];
    let e = &eps[0];
    for (d, dv) in delta.iter().enumerate() {
        // The hand moved by delta; the nut did not (absolute position unchanged, relative moved).
        assert!((un(&o, 14 + d) - (e.obs(t)[14 + d] + dv)).abs() < 1e-5);
        assert!((un(&o, d) - e.obs(t)[d]).abs() < 1e-5);
        assert!((un(&o, 7 + d) - (e.obs(t)[7 + d] - dv)).abs() < 1e-5);
    }
    // Un-normalising the chunk against the perturbed observation gives the demo's own targets.
    let frame: Vec<f32> = (0..23).map(|d| un(&o, d)).collect();
    let acts = n.chunk_to_actions(&c, &frame, 4);
    for (j, a) in acts.iter().enumerate() {
        let want = e.action((t + j).min(e.meta.len - 1));
        for d in 0..4 {
            assert!((a[d] - want[d]).abs() < 1e-4, "j {j} d {d}");
        }
    }
}

#[test]
fn a_perturbed_hand_carries_the_held_nut_and_its_peg_distances() {
    let eps = generate_demos(TaskKind::BimodalSquare, 1, 5, &|_| {}).unwrap();
    let cond = vec![EpisodeCond { per_step: vec![vec![]], weight: 1.0 }];
    let data = PolicyData::build(&eps, &cond, TaskKind::BimodalSquare, 2, 16, 0, &Inputs::default()).unwrap();
    let n = &data.norm;
    let e = &eps[0];
    let grasp = e.meta.events.iter().find(|ev| ev.kind == fpl_core::data::EventKind::Grasped).unwrap().step;
    let t = grasp + 5;
    assert_eq!(data.held[t], Some(0), "the nut is held 5 steps after the grasp");
    assert_eq!(data.held[grasp], None, "the frame of the grasp step is taken before it");
    let w = n.obs_mean.len();
    assert_eq!(w, 23 + 4, "two pegs, (x, y) each");
    let mut o = data.obs[t * 2 * w..(t + 1) * 2 * w].to_vec();
    let mut c = data.chunks[t * 64..(t + 1) * 64].to_vec();
    let delta = [0.02, -0.01, 0.005];
    fpl_core::policy::perturb_hand(n, &mut o, &mut c, 4, delta, data.held[t]);
    let un = |v: &[f32], d: usize| v[w + d] * n.obs_std[d] + n.obs_mean[d];
    let raw = n.with_anchors(e.obs(t));
    for (d, dv) in delta.iter().enumerate() {
        // Hand and nut moved together: absolute positions by delta, the relative one unchanged.
        assert!((un(&o, 14 + d) - (raw[14 + d] + dv)).abs() < 1e-5);
        assert!((un(&o, d) - (raw[d] + dv)).abs() < 1e-5);
        assert!((un(&o, 7 + d) - raw[7 + d]).abs() < 1e-5);
    }
    for a in 0..2 {
        for (d, dv) in delta.iter().take(2).enumerate() {
            let j = 23 + 2 * a + d;
            assert!((un(&o, j) - (raw[j] + dv)).abs() < 1e-5, "anchor {a} dim {d}");
        }
    }
}

#[test]
fn the_policy_anchors_are_where_the_simulator_puts_pegs_and_compartments() {
    use fpl_core::policy::data_consts as c;
    use fpl_core::sim::rearrange::{BREAD_REGION, CAN_REGION};
    let f = |p: [f64; 2]| [p[0] as f32, p[1] as f32];
    let centre = |r: [[f64; 2]; 2]| [f64::midpoint(r[0][0], r[0][1]) as f32, f64::midpoint(r[1][0], r[1][1]) as f32];
    let close = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6;
    assert!(close(c::PEG_LEFT_XY, f(fpl_core::sim::PEG_LEFT_XY)));
    assert!(close(c::PEG_RIGHT_XY, f(fpl_core::sim::PEG_RIGHT_XY)));
    assert!(close(c::BREAD_TARGET_XY, centre(BREAD_REGION)));
    assert!(close(c::CAN_TARGET_XY, centre(CAN_REGION)));
}

/// The grip timer counts the close commands just before each step, and resets on an open one.
#[test]
fn the_grip_timer_counts_close_commands_in_a_row() {
    let grip = [-1.0f32, 1.0, 1.0, 1.0, -1.0, 1.0];
    assert_eq!(grip_timer(|t| grip[t], grip.len()), vec![0, 0, 1, 2, 3, 0, 1]);
    assert_eq!(grip_timer(|_| 1.0, 0), vec![0]);
}

/// With clamped inputs, every frame value is held to the training range widened by a quarter
/// of its spread: values the demos never varied (the nut's tilt) stay pinned, and a value past
/// the range reads like the range's edge.
#[test]
fn clamped_inputs_hold_values_to_the_widened_training_range() {
    let demos = generate_demos(TaskKind::BimodalSquare, 4, 3, &|_| {}).unwrap();
    let cond: Vec<EpisodeCond> = demos.iter().map(|_| EpisodeCond { per_step: vec![vec![]], weight: 1.0 }).collect();
    let inputs = Inputs { clamp: true, ..Inputs::default() };
    let data = PolicyData::build(&demos, &cond, TaskKind::BimodalSquare, 2, 16, 0, &inputs).unwrap();
    let norm = &data.norm;
    let (mut lo, mut hi) = (vec![f32::MAX; 23], vec![f32::MIN; 23]);
    for e in &demos {
        for t in 0..=e.meta.len {
            for (d, x) in e.obs(t).iter().enumerate() {
                lo[d] = lo[d].min(*x);
                hi[d] = hi[d].max(*x);
            }
        }
    }
    for d in 0..23 {
        let m = 0.25 * (hi[d] - lo[d]);
        assert!((norm.obs_range[d][0] - (lo[d] - m)).abs() < 1e-6 && (norm.obs_range[d][1] - (hi[d] + m)).abs() < 1e-6);
    }
    // The nut's tilt (quaternion x, index 3) hardly varies in these demos, so its range stays
    // pinned near 0: a tilt of 0.005 reads as the range's edge, as does a nut far past it in x.
    assert!(norm.obs_range[3][1] < 1e-3 && norm.obs_range[3][0] > -1e-3, "{:?}", norm.obs_range[3]);
    let frame = demos[0].obs(0).to_vec();
    for (d, value) in [(3, 0.005f32), (0, 5.0)] {
        let (mut past, mut edge) = (frame.clone(), frame.clone());
        past[d] = value;
        edge[d] = norm.obs_range[d][1];
        assert_eq!(norm.obs_input(&[&frame, &past], None), norm.obs_input(&[&frame, &edge], None));
    }
    let mut tilted = frame.clone();
    tilted[3] = 0.005;
    // Without the clamp the tilt reaches the network.
    let plain = PolicyData::build(&demos, &cond, TaskKind::BimodalSquare, 2, 16, 0, &Inputs::default()).unwrap();
    assert!(plain.norm.obs_range.is_empty());
    assert_ne!(plain.norm.obs_input(&[&frame, &tilted], None), plain.norm.obs_input(&[&frame, &frame], None));
}
