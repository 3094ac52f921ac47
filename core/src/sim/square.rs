//! Bimodal Square: put the square nut on the RIGHT peg (the inverted variant: the LEFT peg).

use super::world::{GraspableSpec, World};
use super::{StepResult, Task, push_f32};
use crate::Result;
use crate::data::{Event, EventKind, Outcome, Peg, SceneDesc, TaskKind};
use crate::rng::Rng;

/// Peg centres (x, y). Left is +y, the robot's left when it faces +x.
pub const PEG_LEFT_XY: [f64; 2] = [0.23, 0.10];
pub const PEG_RIGHT_XY: [f64; 2] = [0.23, -0.10];
/// Table top height.
pub const TABLE_TOP_Z: f64 = 0.82;
/// Nut centre height when it rests on the table.
pub const NUT_REST_Z: f64 = 0.83;
/// Peg tops are at this height; a nut resting on top sits at about 0.96.
pub const PEG_TOP_Z: f64 = 0.95;
/// "On the peg": the nut centre within this of the peg axis in x and y ...
pub const ON_PEG_XY_M: f64 = 0.03;
/// ... and below this height, i.e. slid at least 8 cm down from resting on the peg top.
pub const ON_PEG_MAX_Z: f64 = 0.87;
/// The nut's handle centre in the nut frame: where the gripper takes it.
pub const HANDLE_LOCAL: [f64; 3] = [0.054, 0.0, 0.0];
/// Where the hand starts.
pub const HOME: [f64; 3] = [-0.05, 0.0, 1.05];
/// Evaluation horizon (control steps).
pub const HORIZON: usize = 500;

/// The oracle axes of this task.
pub const AXES: &[&str] = &["speed", "peg"];
/// Observation layout (23-D, as robomimic's low-dim square).
pub const OBS_LAYOUT: &[(&str, usize)] = &[
    ("nut position", 3),
    ("nut quaternion (x, y, z, w)", 4),
    ("nut position relative to the grip point", 3),
    ("nut quaternion relative to the hand (x, y, z, w)", 4),
    ("grip point position", 3),
    ("hand quaternion (x, y, z, w)", 4),
    ("finger positions", 2),
];

const MJCF: &str = include_str!("../../../assets/bimodal_square.xml");

/// The Bimodal Square task (normal or inverted).
pub struct BimodalSquare {
    kind: TaskKind,
    world: World,
    nut: usize,
    t: usize,
    peg_seen: Peg,
    first_success: Option<usize>,
}

impl BimodalSquare {
    /// Builds the task; `kind` is `BimodalSquare` or `BimodalSquareInverted`.
    pub fn new(kind: TaskKind) -> Result<Self> {
        let mut world = World::new(MJCF)?;
        world.support_height_m = TABLE_TOP_Z;
        world.add_graspable(&GraspableSpec {
            name: "nut",
            body: "nut",
            weld: "grasp_nut",
            grasp_local: HANDLE_LOCAL,
            half_width_m: 0.0165,
            tolerance_m: [0.02, 0.015, 0.02],
        })?;
        let nut = world.body("nut")?;
        let mut task = Self { kind, world, nut, t: 0, peg_seen: Peg::None, first_success: None };
        task.reset(0);
        Ok(task)
    }

    /// Where the nut starts for `seed`: (x, y, yaw).
    pub fn initial_nut(seed: u64) -> (f64, f64, f64) {
        let mut rng = Rng::derive(seed, 0x5EED_0001);
        let x = rng.uniform(-0.2, 0.0);
        let y = rng.uniform(-0.2, 0.2);
        let yaw = rng.uniform(-0.25, 0.25);
        (x, y, yaw)
    }

    /// Which peg the nut is on now (settled or sliding, below [`ON_PEG_MAX_Z`], not held).
    pub fn peg_now(&self) -> Peg {
        if self.world.held.is_some() {
            return Peg::None;
        }
        let p = self.world.body_pos(self.nut);
        let on = |peg: [f64; 2]| {
            (p[0] - peg[0]).abs() < ON_PEG_XY_M && (p[1] - peg[1]).abs() < ON_PEG_XY_M && p[2] < ON_PEG_MAX_Z
        };
        if on(PEG_RIGHT_XY) {
            Peg::Right
        } else if on(PEG_LEFT_XY) {
            Peg::Left
        } else {
            Peg::None
        }
    }

    fn success_peg(&self) -> Peg {
        if self.kind == TaskKind::BimodalSquareInverted { Peg::Left } else { Peg::Right }
    }
}

impl Task for BimodalSquare {
    fn kind(&self) -> TaskKind {
        self.kind
    }

    fn obs_dim(&self) -> usize {
        23
    }

    fn horizon(&self) -> usize {
        HORIZON
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let (x, y, yaw) = Self::initial_nut(seed);
        self.world.reset(HOME);
        // The joint is named like the body; a failure here would mean a broken bundled MJCF.
        if let Err(e) = self.world.place_free_body("nut", [x, y, NUT_REST_Z + 0.002], yaw) {
            tracing::error!("bimodal square reset: {e}");
        }
        self.world.settle(50);
        self.t = 0;
        self.peg_seen = Peg::None;
        self.first_success = None;
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> StepResult {
        self.t += 1;
        let mut events = self.world.apply_action(action, self.t);
        let peg = self.peg_now();
        if peg != Peg::None && peg != self.peg_seen {
            events.push(Event { step: self.t, kind: EventKind::OnPeg, object: peg.name().into(), height_m: None });
        }
        self.peg_seen = peg;
        if self.first_success.is_none() && self.success() {
            self.first_success = Some(self.t);
        }
        StepResult { obs: self.observe(), events, done: self.t >= HORIZON }
    }

    fn observe(&self) -> Vec<f32> {
        let p = self.world.body_pos(self.nut);
        let q = self.world.body_quat(self.nut); // w, x, y, z
        let h = self.world.hand_pos();
        let f = self.world.finger_qpos();
        let mut o = Vec::with_capacity(23);
        push_f32(&mut o, &p);
        push_f32(&mut o, &[q[1], q[2], q[3], q[0]]);
        push_f32(&mut o, &[p[0] - h[0], p[1] - h[1], p[2] - h[2]]);
        push_f32(&mut o, &[q[1], q[2], q[3], q[0]]);
        push_f32(&mut o, &h);
        push_f32(&mut o, &[0.0, 0.0, 0.0, 1.0]);
        push_f32(&mut o, &f);
        o
    }

    fn steps(&self) -> usize {
        self.t
    }

    fn success(&self) -> bool {
        self.peg_now() == self.success_peg()
    }

    fn first_success_step(&self) -> Option<usize> {
        self.first_success
    }

    fn outcome(&self) -> Outcome {
        Outcome::Square { peg: self.peg_now() }
    }

    fn scene(&self) -> SceneDesc {
        self.world.scene(self.kind.data_task())
    }

    fn object_pos(&self, name: &str) -> Option<[f64; 3]> {
        (name == "nut").then(|| self.world.body_pos(self.nut))
    }

    fn world(&self) -> &World {
        &self.world
    }

    fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }
}

impl BimodalSquare {
    /// Nut yaw (rad) now, from its quaternion.
    pub fn nut_yaw(&self) -> f64 {
        let q = self.world.body_quat(self.nut);
        (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
    }
}
