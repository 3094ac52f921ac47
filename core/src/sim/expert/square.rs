//! The Bimodal Square expert: picks the nut by its handle and puts it on a chosen peg, at a
//! speed set by a speed factor (sf > 1 is slower). Timing after the reference collector:
//! about 90 * sf + 120 steps.

use serde::{Deserialize, Serialize};

use super::Expert;
use super::path::{Path, to_action};
use crate::data::{Outcome, Peg};
use crate::rng::Rng;
use crate::sim::square::{HANDLE_LOCAL, PEG_LEFT_XY, PEG_RIGHT_XY};
use crate::sim::{ACTION_DIM, Task};

const OPEN: f64 = -1.0;
const CLOSE: f64 = 1.0;
/// Steps the expert keeps going after the nut is on a peg, so it settles and an annotator (or
/// the reward model) sees it resting there.
const STEPS_AFTER_PEG: usize = 20;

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
        let n = |base: f64| (base * sf) as usize;
        let j = self.plan.jitter_m;
        let mut p = Path::default();
        p.line(task.hand_pos(), above_nut, OPEN, n(40.0).max(1));
        p.wait(above_nut, OPEN, n(10.0));
        p.bezier(above_nut, grasp, OPEN, 30, j, &mut self.rng);
        p.wait(grasp, OPEN, n(5.0));
        p.wait(grasp, CLOSE, n(15.0).max(1));
        p.bezier(grasp, above_nut, CLOSE, 30, j, &mut self.rng);
        p.wait(above_nut, CLOSE, n(20.0));
        p.bezier(above_nut, above_peg, CLOSE, 30, j, &mut self.rng);
        p.line(above_peg, insert, CLOSE, 25);
        p.wait(insert, OPEN, 3);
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
