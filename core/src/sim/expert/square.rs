//! The Bimodal Square expert: picks the nut by its handle and puts it on a chosen peg, at a
//! speed set by a speed factor (sf > 1 is slower). Timing after the reference collector, about
//! 90 * sf + 120 steps, varied per demo and per phase (`super::pace`).

use serde::{Deserialize, Serialize};

use super::Expert;
use super::pace::{Pace, dist};
use super::path::{Path, to_action};
use super::{CLOSE, OPEN};
use crate::data::{Outcome, Peg};
use crate::rng::Rng;
use crate::sim::square::{HANDLE_LOCAL, PEG_LEFT_XY, PEG_RIGHT_XY};
use crate::sim::{ACTION_DIM, Task};

/// Steps the expert keeps going after the nut is on a peg, so it settles and an annotator (or
/// the reward model) sees it resting there.
const STEPS_AFTER_PEG: usize = 20;
/// The distances (m) at which the approach and the transit take their nominal steps: the hand's
/// start to above the nut, and above the nut to above a peg, for a nut at the middle of its range.
const APPROACH_M: f64 = 0.15;
const TRANSIT_M: f64 = 0.38;
/// The most steps from the start to the gripper's opening over the peg (the reference's sf-4
/// demos take about 470).
const MAX_TO_RELEASE: usize = 470;

/// What one demo does: which peg, how slowly, how wobbly.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SquarePlan {
    pub peg: Peg,
    pub speed_factor: f64,
    /// Bezier control-point jitter of this demo (m).
    pub jitter_m: f64,
    /// Where the nut is released relative to the peg axis (x, y); zero for every sampled demo.
    #[serde(default)]
    pub peg_offset_m: [f64; 2],
}

impl SquarePlan {
    /// The paper's demo distribution: a random peg; LEFT at sf ~ U(1, 4), RIGHT only at U(3, 4);
    /// jitter ~ U(0, 0.12) m.
    pub fn sample(rng: &mut Rng) -> Self {
        let peg = if rng.chance(0.5) { Peg::Left } else { Peg::Right };
        let speed_factor = if peg == Peg::Left { rng.uniform(1.0, 4.0) } else { rng.uniform(3.0, 4.0) };
        Self { peg, speed_factor, jitter_m: rng.uniform(0.0, 0.12), peg_offset_m: [0.0, 0.0] }
    }
}

/// Follows a [`SquarePlan`], planned from the nut's pose at the first call.
pub struct SquareExpert {
    plan: SquarePlan,
    rng: Rng,
    path: Option<Path>,
    on_peg_for: usize,
}

impl SquareExpert {
    /// An expert for `plan`; `rng` draws the path jitter.
    pub fn new(plan: SquarePlan, rng: Rng) -> Self {
        Self { plan, rng, path: None, on_peg_for: 0 }
    }

    fn build(&mut self, task: &dyn Task) -> Path {
        let obs = task.observe();
        let nut = [f64::from(obs[0]), f64::from(obs[1]), f64::from(obs[2])];
        let (qx, qy, qz, qw) = (f64::from(obs[3]), f64::from(obs[4]), f64::from(obs[5]), f64::from(obs[6]));
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        let (s, c) = yaw.sin_cos();
        let offset = [c * HANDLE_LOCAL[0] - s * HANDLE_LOCAL[1], s * HANDLE_LOCAL[0] + c * HANDLE_LOCAL[1]];
        let grasp = [nut[0] + offset[0], nut[1] + offset[1], nut[2]];
        let peg = if self.plan.peg == Peg::Left { PEG_LEFT_XY } else { PEG_RIGHT_XY };
        let above_nut = [grasp[0], grasp[1], grasp[2] + 0.15];
        let (dx, dy) = (self.plan.peg_offset_m[0], self.plan.peg_offset_m[1]);
        let above_peg = [peg[0] + offset[0] + dx, peg[1] + offset[1] + dy, 1.0];
        let insert = [above_peg[0], above_peg[1], 0.965];
        let retreat = [insert[0], insert[1], insert[2] + 0.12];
        let sf = self.plan.speed_factor;
        let j = self.plan.jitter_m;
        let rng = &mut self.rng;
        let pace = Pace::sample(rng);
        let hand = task.hand_pos();
        // Phase lengths: the reference collector's, times the speed factor where it had it, with
        // this demo's pace, each phase's noise and the occasional pause (`Pace`): approach, wait,
        // descend, wait, close, lift, wait, transit, pause, insert, open.
        let mut n = [
            pace.motion(40.0 * sf, dist(hand, above_nut), APPROACH_M, rng).max(1),
            pace.phase(10.0 * sf, rng) + Pace::pause(rng),
            pace.phase(30.0, rng).max(1),
            pace.phase(5.0 * sf, rng),
            pace.hold(15.0 * sf, rng),
            pace.phase(30.0, rng).max(1),
            pace.phase(20.0 * sf, rng) + Pace::pause(rng),
            pace.motion(30.0, dist(above_nut, above_peg), TRANSIT_M, rng).max(1),
            Pace::pause(rng),
            pace.hold(25.0, rng),
            pace.hold(3.0, rng),
        ];
        // The slowest demos keep to the reference's longest (sf 4: the nut on its peg by step
        // 475), so every demo still places it within the evaluation horizon: the phases before
        // the insertion shrink in proportion.
        let total: usize = n.iter().sum();
        if total > MAX_TO_RELEASE {
            let fixed: usize = n[9] + n[10];
            let f = (MAX_TO_RELEASE - fixed) as f64 / (total - fixed) as f64;
            for k in n.iter_mut().take(9) {
                *k = ((*k as f64 * f).floor() as usize).max(1);
            }
        }
        let mut p = Path::default();
        p.line(hand, above_nut, OPEN, n[0]);
        p.wait(above_nut, OPEN, n[1]);
        p.bezier(above_nut, grasp, OPEN, n[2], j, rng);
        p.wait(grasp, OPEN, n[3]);
        p.wait(grasp, CLOSE, n[4]);
        p.bezier(grasp, above_nut, CLOSE, n[5], j, rng);
        p.wait(above_nut, CLOSE, n[6]);
        p.bezier(above_nut, above_peg, CLOSE, n[7], j, rng);
        p.wait(above_peg, CLOSE, n[8]);
        p.line(above_peg, insert, CLOSE, n[9]);
        p.wait(insert, OPEN, n[10]);
        p.line(insert, retreat, OPEN, 10);
        p.wait(retreat, OPEN, 150);
        p
    }
}

impl Expert for SquareExpert {
    fn act(&mut self, task: &dyn Task) -> Option<[f32; ACTION_DIM]> {
        if matches!(task.outcome(), Outcome::Square { peg } if peg != Peg::None) {
            self.on_peg_for += 1;
            if self.on_peg_for > STEPS_AFTER_PEG {
                return None;
            }
        }
        if self.path.is_none() {
            self.path = Some(self.build(task));
        }
        self.path.as_mut().and_then(Path::next_step).map(to_action)
    }
}
