//! The Object Rearrangement expert: per object APPROACH 20, DESCEND 20, CLOSE 12, LIFT 26,
//! a grasp check (REGRASP up to 3 attempts), TRANSIT 25, LOWER 15, RELEASE 6, RETREAT 10 steps
//! at the nominal pace, each varied per demo and per phase (approach and transit with their
//! distance; `super::pace`); order, object count, release height, missed grasps and what becomes
//! of each object (placed, dropped in transit, put into the other compartment, put back) are
//! drawn per demo.

use serde::{Deserialize, Serialize};

use super::Expert;
use super::pace::{Pace, dist};
use super::path::{Path, to_action};
use super::{CLOSE, OPEN};
use crate::rng::Rng;
use crate::sim::rearrange::{BIN_FLOOR_Z, OBJECTS};
use crate::sim::{ACTION_DIM, Task};

const CARRY_Z: f64 = 1.05;
const ABOVE_Z: f64 = 1.0;
const MAX_ATTEMPTS: usize = 3;
/// Grip-point height above the bin floor where a put-back object is let go (a gentle release).
const PUT_BACK_H: f64 = 0.06;
/// Steps the expert idles after its last object.
const STEPS_AFTER: usize = 5;
/// The distances (m) at which the approach and the transit take their nominal steps.
const APPROACH_M: f64 = 0.35;
const TRANSIT_M: f64 = 0.5;

/// What the expert does with an object once it holds it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Handling {
    /// Into its own compartment (released from the plan's height: gently, or a drop into it).
    #[default]
    Place,
    /// Let go at carry height part of the way there, over the source bin: it lands outside
    /// every compartment.
    DropInTransit,
    /// Into the other object's compartment.
    OtherCompartment,
    /// Lifted, then set down again where it was picked up.
    PutBack,
}

impl Handling {
    /// Drawn per object: dropped in transit 15%, the other compartment 10%, put back 5%, else placed.
    fn sample(rng: &mut Rng) -> Self {
        let u = rng.uniform(0.0, 1.0);
        if u < 0.15 {
            Self::DropInTransit
        } else if u < 0.25 {
            Self::OtherCompartment
        } else if u < 0.30 {
            Self::PutBack
        } else {
            Self::Place
        }
    }
}

/// Which Object Rearrangement demo mix to draw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemoMix {
    /// Every grasped object ends in its own compartment (wrong orders, drops into the
    /// compartment and missed grasps vary): the experiment's mix until issue 26, and what an
    /// experiment folder or code that names no mix gets.
    #[default]
    Placed,
    /// Also handling that does not end in a placement (issue 26): dropped in transit 15%, the
    /// other compartment 10%, put back 5%, per object. The paper's description of its data and
    /// the default of `fpl demos` and `fpl experiment`.
    Handling,
}

/// What one demo does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RearrangePlan {
    /// Object indices (0 = bread, 1 = can) in the order they are moved; only the first
    /// `n_objects` are moved.
    pub order: [usize; 2],
    pub n_objects: usize,
    /// Grip-point height above the bin floor at release, per object index.
    pub release_h_m: [f64; 2],
    /// Whether the first grasp of each object misses (forcing a regrasp).
    pub miss_first_grasp: [bool; 2],
    /// Where in its compartment each object goes (x, y).
    pub target_xy: [[f64; 2]; 2],
    pub jitter_m: f64,
    /// What becomes of each object (by object index) once grasped; plans saved before this field
    /// existed read as [`Handling::Place`].
    #[serde(default)]
    pub handling: [Handling; 2],
    /// For [`Handling::DropInTransit`]: the share of the way to the compartment where it is let go.
    #[serde(default)]
    pub drop_at: [f64; 2],
}

impl RearrangePlan {
    /// The paper's demo mix: order canonical or reversed 50/50, one or two objects, release height
    /// ~ U(0.04, 0.20) m (a drop when >= 0.15, about 31%), a missed first grasp 10% of the time;
    /// every grasped object is placed.
    pub fn sample(rng: &mut Rng) -> Self {
        Self::sample_mix(rng, DemoMix::Placed)
    }

    /// [`Self::sample`] in `mix`: with [`DemoMix::Handling`], per object also a [`Handling`]
    /// (placed 70%), drawn last, so every other field is what the same seed draws in the paper's mix.
    pub fn sample_mix(rng: &mut Rng, mix: DemoMix) -> Self {
        let order = if rng.chance(0.5) { [0, 1] } else { [1, 0] };
        let n_objects = if rng.chance(0.5) { 1 } else { 2 };
        let release_h_m = [rng.uniform(0.04, 0.20), rng.uniform(0.04, 0.20)];
        let miss_first_grasp = [rng.chance(0.1), rng.chance(0.1)];
        let target_xy = [
            [0.2 + rng.uniform(-0.02, 0.02), 0.16 + rng.uniform(-0.02, 0.02)],
            [0.2 + rng.uniform(-0.02, 0.02), 0.40 + rng.uniform(-0.02, 0.02)],
        ];
        let jitter_m = rng.uniform(0.0, 0.05);
        let (handling, drop_at) = match mix {
            DemoMix::Placed => ([Handling::Place; 2], [0.4; 2]),
            DemoMix::Handling => {
                let handling = [Handling::sample(rng), Handling::sample(rng)];
                (handling, [rng.uniform(0.25, 0.5), rng.uniform(0.25, 0.5)])
            }
        };
        Self { order, n_objects, release_h_m, miss_first_grasp, target_xy, jitter_m, handling, drop_at }
    }

    /// Where object `obj` is carried to from `pick` (x, y), by its handling.
    fn destination(&self, obj: usize, pick: [f64; 2]) -> [f64; 2] {
        let own = self.target_xy[obj];
        match self.handling[obj] {
            Handling::Place => own,
            Handling::DropInTransit => {
                let f = self.drop_at[obj];
                [pick[0] + f * (own[0] - pick[0]), pick[1] + f * (own[1] - pick[1])]
            }
            // The far half of the other compartment, clear of where the other object goes.
            Handling::OtherCompartment => {
                let other = self.target_xy[1 - obj];
                [other[0], other[1] + if obj == 0 { 0.06 } else { -0.06 }]
            }
            Handling::PutBack => pick,
        }
    }

    /// A careful canonical two-object plan (bread then can, low releases), for tests.
    pub fn careful_canonical() -> Self {
        Self {
            order: [0, 1],
            n_objects: 2,
            release_h_m: [0.06, 0.07],
            miss_first_grasp: [false, false],
            target_xy: [[0.2, 0.16], [0.2, 0.40]],
            jitter_m: 0.0,
            handling: [Handling::Place; 2],
            drop_at: [0.4; 2],
        }
    }

    /// "bread>can x2"-style label.
    pub fn mode(&self) -> String {
        let names: Vec<_> = self.order.iter().take(self.n_objects).map(|&i| OBJECTS[i]).collect();
        format!("{} x{}", names.join(">"), self.n_objects)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Start,
    Approach,
    Descend,
    Close,
    Lift,
    Transit,
    Lower,
    Release,
    Retreat,
    Finished,
}

/// Follows a [`RearrangePlan`], reacting to missed grasps.
pub struct RearrangeExpert {
    plan: RearrangePlan,
    rng: Rng,
    pace: Pace,
    path: Path,
    phase: Phase,
    /// Position in `plan.order`.
    k: usize,
    attempt: usize,
    idle: usize,
    /// Where the held object was lifted from (x, y).
    pick: [f64; 2],
}

impl RearrangeExpert {
    /// An expert for `plan`; `rng` draws the path jitter.
    pub fn new(plan: RearrangePlan, mut rng: Rng) -> Self {
        let pace = Pace::sample(&mut rng);
        Self { plan, rng, pace, path: Path::default(), phase: Phase::Start, k: 0, attempt: 0, idle: 0, pick: [0.0; 2] }
    }

    fn object(&self) -> usize {
        self.plan.order[self.k]
    }

    /// Builds the segment of the next phase from the current state.
    fn advance(&mut self, task: &dyn Task) {
        let hand = task.hand_pos();
        let obj = self.object();
        let name = OBJECTS[obj];
        let obj_pos = task.object_pos(name).unwrap_or(hand);
        let j = self.plan.jitter_m;
        let (next, grip, to, n) = match self.phase {
            Phase::Start | Phase::Retreat => {
                let next_k = if self.phase == Phase::Start { 0 } else { self.k + 1 };
                if next_k >= self.plan.n_objects {
                    self.phase = Phase::Finished;
                    return;
                }
                self.k = next_k;
                self.attempt = 0;
                let p = task.object_pos(OBJECTS[self.object()]).unwrap_or(hand);
                (Phase::Approach, OPEN, [p[0], p[1], ABOVE_Z], 20)
            }
            Phase::Approach => {
                let mut g = obj_pos;
                if self.attempt == 0 && self.plan.miss_first_grasp[obj] {
                    g[0] += 0.035;
                }
                (Phase::Descend, OPEN, g, 20)
            }
            Phase::Descend => (Phase::Close, CLOSE, hand, 12),
            Phase::Close => (Phase::Lift, CLOSE, [hand[0], hand[1], CARRY_Z], 26),
            Phase::Lift => {
                if task.held_object() == Some(name) {
                    self.pick = [hand[0], hand[1]];
                    let to = self.plan.destination(obj, self.pick);
                    (Phase::Transit, CLOSE, [to[0], to[1], CARRY_Z], 25)
                } else {
                    self.attempt += 1;
                    if self.attempt >= MAX_ATTEMPTS {
                        // Give up on this object: pretend it was delivered and move on.
                        self.phase = Phase::Retreat;
                        self.path.wait(hand, OPEN, 1);
                        return;
                    }
                    self.path.wait(hand, OPEN, 4);
                    (Phase::Approach, OPEN, [obj_pos[0], obj_pos[1], ABOVE_Z], 20)
                }
            }
            Phase::Transit => match self.plan.handling[obj] {
                // Let go at carry height.
                Handling::DropInTransit => (Phase::Release, OPEN, hand, 6),
                Handling::PutBack => (Phase::Lower, CLOSE, [hand[0], hand[1], BIN_FLOOR_Z + PUT_BACK_H], 15),
                Handling::Place | Handling::OtherCompartment => {
                    (Phase::Lower, CLOSE, [hand[0], hand[1], BIN_FLOOR_Z + self.plan.release_h_m[obj]], 15)
                }
            },
            Phase::Lower => (Phase::Release, OPEN, hand, 6),
            Phase::Release => (Phase::Retreat, OPEN, [hand[0], hand[1], CARRY_Z], 10),
            Phase::Finished => return,
        };
        let from = self.path.last(hand);
        let (pace, rng) = (&self.pace, &mut self.rng);
        let n = f64::from(n);
        let n = match next {
            Phase::Approach => pace.motion(n, dist(from, to), APPROACH_M, rng),
            Phase::Transit => pace.motion(n, dist(from, to), TRANSIT_M, rng),
            Phase::Close | Phase::Release => pace.hold(n, rng),
            _ => pace.phase(n, rng).max(1),
        };
        match next {
            Phase::Approach | Phase::Transit => self.path.bezier(from, to, grip, n, j, rng),
            _ => self.path.line(from, to, grip, n),
        }
        let pause = Pace::pause(rng);
        self.path.wait(to, grip, 1 + pause);
        self.phase = next;
    }
}

impl Expert for RearrangeExpert {
    fn act(&mut self, task: &dyn Task) -> Option<[f32; ACTION_DIM]> {
        while self.path.remaining() == 0 && self.phase != Phase::Finished {
            self.advance(task);
        }
        if let Some(s) = self.path.next_step() {
            return Some(to_action(s));
        }
        self.idle += 1;
        if self.idle > STEPS_AFTER {
            return None;
        }
        let h = task.hand_pos();
        Some([h[0] as f32, h[1] as f32, h[2] as f32, OPEN as f32])
    }
}
