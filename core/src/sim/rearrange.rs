//! Object Rearrangement: bread then can, each into its compartment of the target bin, neither
//! released from higher than [`DROP_HEIGHT_M`].

use super::world::{GraspableSpec, World};
use super::{StepResult, Task, push_f32};
use crate::Result;
use crate::data::{Event, EventKind, Outcome, RearrangeOutcome, SceneDesc, TaskKind};
use crate::rng::Rng;

/// Bin floor height (both bins).
pub const BIN_FLOOR_Z: f64 = 0.8;
/// A release with the grip point this high or higher above the bin floor is a drop.
pub const DROP_HEIGHT_M: f64 = 0.15;
/// Target compartments: x range, y range; z must lie in (0.8, 0.9).
pub const BREAD_REGION: [[f64; 2]; 2] = [[0.1, 0.295], [0.035, 0.28]];
pub const CAN_REGION: [[f64; 2]; 2] = [[0.1, 0.295], [0.28, 0.525]];
/// Centre of the source bin.
pub const SOURCE_BIN_XY: [f64; 2] = [0.1, -0.25];
/// Where the hand starts.
pub const HOME: [f64; 3] = [0.1, -0.1, 1.1];
/// Evaluation horizon (control steps).
pub const HORIZON: usize = 500;
/// Object names, in canonical order.
pub const OBJECTS: [&str; 2] = ["bread", "can"];

/// The oracle axes of this task.
pub const AXES: &[&str] = &["order", "bread placed", "can placed", "bread dropped", "can dropped"];
/// Observation layout (29-D).
pub const OBS_LAYOUT: &[(&str, usize)] = &[
    ("bread position", 3),
    ("bread quaternion (x, y, z, w)", 4),
    ("bread position relative to the grip point", 3),
    ("can position", 3),
    ("can quaternion (x, y, z, w)", 4),
    ("can position relative to the grip point", 3),
    ("grip point position", 3),
    ("hand quaternion (x, y, z, w)", 4),
    ("finger positions", 2),
];

const MJCF: &str = include_str!("../../../assets/object_rearrangement.xml");
const HALF_HEIGHT: [f64; 2] = [0.02, 0.04];

/// The Object Rearrangement task.
pub struct ObjectRearrangement {
    world: World,
    bodies: [usize; 2],
    t: usize,
    /// Step at which each object was last seen entering its compartment (cleared if it leaves).
    placed_step: [Option<usize>; 2],
    /// Height of the last release of each object, and the one that led to its placement.
    last_release_h: [Option<f32>; 2],
    placed_release_h: [Option<f32>; 2],
    first_success: Option<usize>,
}

impl ObjectRearrangement {
    /// Builds the task.
    pub fn new() -> Result<Self> {
        let mut world = World::new(MJCF)?;
        world.support_height_m = BIN_FLOOR_Z;
        world.bounds = [[-0.15, 0.35], [-0.55, 0.6], [0.8, 1.25]];
        for (name, half_width) in [("bread", 0.025), ("can", 0.03)] {
            world.add_graspable(&GraspableSpec {
                name,
                body: name,
                weld: if name == "bread" { "grasp_bread" } else { "grasp_can" },
                grasp_local: [0.0, 0.0, 0.0],
                half_width_m: half_width,
                tolerance_m: [0.02, 0.02, 0.025],
            })?;
        }
        let bodies = [world.body("bread")?, world.body("can")?];
        let mut task = Self {
            world,
            bodies,
            t: 0,
            placed_step: [None; 2],
            last_release_h: [None; 2],
            placed_release_h: [None; 2],
            first_success: None,
        };
        task.reset(0);
        Ok(task)
    }

    /// Initial (x, y) of bread and can for `seed`.
    pub fn initial_positions(seed: u64) -> [[f64; 2]; 2] {
        let mut rng = Rng::derive(seed, 0x5EED_0002);
        let offsets = [[0.049, -0.1225], [0.0975, 0.1225]];
        offsets.map(|o| {
            [SOURCE_BIN_XY[0] + o[0] + rng.uniform(-0.03, 0.03), SOURCE_BIN_XY[1] + o[1] + rng.uniform(-0.03, 0.03)]
        })
    }

    /// The compartment of object `i` (0 = bread, 1 = can).
    pub fn region(i: usize) -> [[f64; 2]; 2] {
        if i == 0 { BREAD_REGION } else { CAN_REGION }
    }

    fn in_region(&self, i: usize) -> bool {
        let p = self.world.body_pos(self.bodies[i]);
        let r = Self::region(i);
        p[0] > r[0][0] && p[0] < r[0][1] && p[1] > r[1][0] && p[1] < r[1][1] && p[2] > 0.8 && p[2] < 0.9
    }

    fn placed_now(&self, i: usize) -> bool {
        self.world.held != Some(i) && self.in_region(i)
    }

    /// The per-axis facts of the current state.
    pub fn rearrange_outcome(&self) -> RearrangeOutcome {
        let placed = [self.placed_now(0), self.placed_now(1)];
        let step = |i: usize| if placed[i] { self.placed_step[i] } else { None };
        let order = match (step(0), step(1)) {
            (None, None) => 0,
            (Some(_), None) => 1,
            (None, Some(_)) => -1,
            (Some(b), Some(c)) => {
                if b <= c {
                    1
                } else {
                    -1
                }
            }
        };
        let drop = |i: usize| -> i8 {
            if !placed[i] {
                0
            } else if self.placed_release_h[i].is_some_and(|h| f64::from(h) >= DROP_HEIGHT_M) {
                -1
            } else {
                1
            }
        };
        RearrangeOutcome {
            bread_placed: placed[0],
            can_placed: placed[1],
            order,
            bread_drop: drop(0),
            can_drop: drop(1),
        }
    }
}

impl Task for ObjectRearrangement {
    fn kind(&self) -> TaskKind {
        TaskKind::ObjectRearrangement
    }

    fn obs_dim(&self) -> usize {
        29
    }

    fn horizon(&self) -> usize {
        HORIZON
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let start = Self::initial_positions(seed);
        self.world.reset(HOME);
        for (i, name) in OBJECTS.iter().enumerate() {
            let pos = [start[i][0], start[i][1], BIN_FLOOR_Z + HALF_HEIGHT[i] + 0.002];
            if let Err(e) = self.world.place_free_body(name, pos, 0.0) {
                tracing::error!("object rearrangement reset: {e}");
            }
        }
        self.world.settle(50);
        self.t = 0;
        self.placed_step = [None; 2];
        self.last_release_h = [None; 2];
        self.placed_release_h = [None; 2];
        self.first_success = None;
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> StepResult {
        self.t += 1;
        let mut events = self.world.apply_action(action, self.t);
        for e in &events {
            if e.kind == EventKind::Released
                && let Some(i) = OBJECTS.iter().position(|&o| o == e.object)
            {
                self.last_release_h[i] = e.height_m;
            }
        }
        for (i, name) in OBJECTS.iter().enumerate() {
            let now = self.placed_now(i);
            match (now, self.placed_step[i]) {
                (true, None) => {
                    self.placed_step[i] = Some(self.t);
                    self.placed_release_h[i] = self.last_release_h[i];
                    events.push(Event {
                        step: self.t,
                        kind: EventKind::EnteredTarget,
                        object: (*name).into(),
                        height_m: None,
                    });
                }
                (false, Some(_)) => self.placed_step[i] = None,
                _ => {}
            }
        }
        if self.first_success.is_none() && self.success() {
            self.first_success = Some(self.t);
        }
        StepResult { obs: self.observe(), events, done: self.t >= HORIZON }
    }

    fn observe(&self) -> Vec<f32> {
        let h = self.world.hand_pos();
        let mut o = Vec::with_capacity(29);
        for &b in &self.bodies {
            let p = self.world.body_pos(b);
            let q = self.world.body_quat(b);
            push_f32(&mut o, &p);
            push_f32(&mut o, &[q[1], q[2], q[3], q[0]]);
            push_f32(&mut o, &[p[0] - h[0], p[1] - h[1], p[2] - h[2]]);
        }
        push_f32(&mut o, &h);
        push_f32(&mut o, &[0.0, 0.0, 0.0, 1.0]);
        push_f32(&mut o, &self.world.finger_qpos());
        o
    }

    fn steps(&self) -> usize {
        self.t
    }

    fn success(&self) -> bool {
        self.rearrange_outcome().strict_success()
    }

    fn first_success_step(&self) -> Option<usize> {
        self.first_success
    }

    fn outcome(&self) -> Outcome {
        Outcome::Rearrangement(self.rearrange_outcome())
    }

    fn scene(&self) -> SceneDesc {
        self.world.scene(TaskKind::ObjectRearrangement)
    }

    fn object_pos(&self, name: &str) -> Option<[f64; 3]> {
        OBJECTS.iter().position(|&o| o == name).map(|i| self.world.body_pos(self.bodies[i]))
    }

    fn world(&self) -> &World {
        &self.world
    }

    fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }
}
