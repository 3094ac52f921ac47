//! Simulation on MuJoCo 3.17 through `mujoco-rs` (native only, feature `mujoco`): the tasks, their
//! scripted experts, and the loop that records episodes.
//!
//! Actions are absolute: `[x, y, z, grip]` = the world position the grip point should move to
//! (the hand moves at most [`world::MAX_STEP_M`] per step toward it) and the gripper command
//! (`grip > 0` closes, otherwise open). Control runs at 20 Hz over 25 physics steps of 2 ms.

mod demos;
mod episode_loop;
pub mod expert;
pub mod rearrange;
pub mod square;
pub mod world;

use std::path::Path;

pub use demos::{
    DemoSummary, EventSteps, ModeSummary, demo_seed, event_steps, generate_demos, generate_demos_mix, one_demo,
    one_demo_mix, summarize,
};
pub use episode_loop::{EpisodeRecorder, run_episode};
pub use mujoco_rs::prelude::{MjData, MjModel};
pub use rearrange::{DROP_HEIGHT_M, ObjectRearrangement};
pub use square::{BimodalSquare, PEG_LEFT_XY, PEG_RIGHT_XY};

use crate::data::{Event, Outcome, SceneDesc, TaskKind};
use crate::{Error, Result};

/// Control frequency.
pub const CONTROL_HZ: f64 = 20.0;
/// Physics timestep.
pub const PHYSICS_DT_S: f64 = 0.002;
/// Dimension of every task's action: target position (3) + grip.
pub const ACTION_DIM: usize = 4;

/// What one control step produced.
#[derive(Clone, Debug)]
pub struct StepResult {
    pub obs: Vec<f32>,
    pub events: Vec<Event>,
    /// The evaluation horizon is reached.
    pub done: bool,
}

/// A simulated manipulation task.
pub trait Task: Send {
    /// Which task this is (the inverted square differs from the square only in `success`).
    fn kind(&self) -> TaskKind;
    /// Size of the observation vector.
    fn obs_dim(&self) -> usize;
    /// Evaluation horizon in control steps.
    fn horizon(&self) -> usize;
    /// Resets to the initial state drawn from `seed`; returns the first observation.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Applies one action (see the module docs) for one control step.
    fn step(&mut self, action: &[f32]) -> StepResult;
    /// The current observation.
    fn observe(&self) -> Vec<f32>;
    /// Control steps taken since reset.
    fn steps(&self) -> usize;
    /// Whether the current state is a success of this task.
    fn success(&self) -> bool;
    /// The first step at which the state was a success, if any.
    fn first_success_step(&self) -> Option<usize>;
    /// The task-specific outcome of the current state.
    fn outcome(&self) -> Outcome;
    /// Poses of all bodies (`n_bodies x 7`: pos, quat wxyz).
    fn body_poses(&self) -> Vec<f32> {
        self.world().body_poses()
    }
    /// Number of bodies in `body_poses`.
    fn n_bodies(&self) -> usize {
        self.world().n_bodies()
    }
    /// The drawable scene.
    fn scene(&self) -> SceneDesc;
    /// Where the grip point is now.
    fn hand_pos(&self) -> [f64; 3] {
        self.world().hand_pos()
    }
    /// Name of the object held now.
    fn held_object(&self) -> Option<&'static str> {
        let w = self.world();
        w.held.map(|i| w.graspables[i].name)
    }
    /// World position of a named object (e.g. "nut", "bread", "can").
    fn object_pos(&self, name: &str) -> Option<[f64; 3]>;
    /// The shared MuJoCo plumbing.
    fn world(&self) -> &world::World;
    /// Mutable access to it (benchmarks, tests placing bodies).
    fn world_mut(&mut self) -> &mut world::World;
}

/// Static facts about a task for `fpl sim info`.
#[derive(Clone, Debug)]
pub struct TaskInfo {
    pub kind: TaskKind,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub horizon: usize,
    pub n_bodies: usize,
    /// The oracle axes this task knows.
    pub axes: &'static [&'static str],
    /// What each observation slice means.
    pub obs_layout: &'static [(&'static str, usize)],
    pub action_layout: &'static str,
}

/// The error of every simulator call on an imported dataset's project.
pub fn no_simulator() -> crate::Error {
    crate::Error::Invalid(
        "this project was imported from a dataset: it has no simulator to run episodes in (rollouts, \
         evaluation and steering need one of the simulated tasks)"
            .into(),
    )
}

/// Builds a task.
pub fn make_task(kind: TaskKind) -> Result<Box<dyn Task>> {
    Ok(match kind {
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => Box::new(BimodalSquare::new(kind)?),
        TaskKind::ObjectRearrangement => Box::new(ObjectRearrangement::new()?),
        TaskKind::Dataset => return Err(no_simulator()),
    })
}

/// Facts about a task (compiles it once).
pub fn task_info(kind: TaskKind) -> Result<TaskInfo> {
    let task = make_task(kind)?;
    let (axes, obs_layout): (&'static [&'static str], &'static [(&'static str, usize)]) = match kind {
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => (square::AXES, square::OBS_LAYOUT),
        TaskKind::ObjectRearrangement => (rearrange::AXES, rearrange::OBS_LAYOUT),
        TaskKind::Dataset => return Err(no_simulator()),
    };
    Ok(TaskInfo {
        kind,
        obs_dim: task.obs_dim(),
        action_dim: ACTION_DIM,
        horizon: task.horizon(),
        n_bodies: task.n_bodies(),
        axes,
        obs_layout,
        action_layout: "absolute grip-point target x, y, z (m, world frame) + grip (> 0 closes)",
    })
}

/// The MuJoCo library version linked at run time (e.g. "3.17.0").
pub fn mujoco_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}

/// Loads and compiles an MJCF file; the error names the file and MuJoCo's message.
pub fn load_mjcf(path: &Path) -> Result<MjModel> {
    if !path.is_file() {
        return Err(Error::io(path, std::io::Error::from(std::io::ErrorKind::NotFound)));
    }
    MjModel::from_xml(path).map_err(|e| Error::bad_file(path, format!("MuJoCo could not load the MJCF: {e}")))
}

/// f64 array to f32 values appended to `out`.
pub(crate) fn push_f32(out: &mut Vec<f32>, v: &[f64]) {
    out.extend(v.iter().map(|&x| x as f32));
}
