//! Episode records: what one rollout or demonstration is, independent of how it is stored.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The simulated tasks, and `Dataset`: episodes imported from a robomimic or LeRobot dataset (no
/// simulator, scene or oracle). The inverted square shares the square's scene and data; only its
/// success differs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    BimodalSquare,
    BimodalSquareInverted,
    ObjectRearrangement,
    Dataset,
}

impl TaskKind {
    /// Every simulated task, in CLI order (`Dataset` is not one: it has no simulator).
    pub const ALL: [Self; 3] = [Self::BimodalSquare, Self::BimodalSquareInverted, Self::ObjectRearrangement];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::BimodalSquare => "bimodal-square",
            Self::BimodalSquareInverted => "bimodal-square-inverted",
            Self::ObjectRearrangement => "object-rearrangement",
            Self::Dataset => "dataset",
        }
    }

    /// Whether the task runs in the simulator (every task but an imported dataset).
    pub fn has_simulator(self) -> bool {
        self != Self::Dataset
    }

    /// Parses a CLI name of a simulated task; the error lists them.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name).ok_or_else(|| {
            let known: Vec<_> = Self::ALL.iter().map(|t| t.name()).collect();
            Error::Invalid(format!("unknown task '{name}' (known: {})", known.join(", ")))
        })
    }

    /// The task whose data this task uses (the inverted square evaluates on square data).
    pub fn data_task(self) -> Self {
        match self {
            Self::BimodalSquareInverted => Self::BimodalSquare,
            other => other,
        }
    }

    /// Where each object's position relative to the grip point (object - grip, 3 values) sits
    /// in this task's observation.
    pub fn grip_relative_obs_offsets(self) -> &'static [usize] {
        match self {
            Self::BimodalSquare | Self::BimodalSquareInverted => &[7],
            Self::ObjectRearrangement => &[7, 17],
            Self::Dataset => &[],
        }
    }

    /// Where the grip point's world position (3 values) sits in this task's observation (the
    /// simulator's observation layouts; a test in the simulation suite keeps the two in step).
    /// None for an imported dataset, whose observation layout is its own.
    pub fn grip_obs_offset(self) -> Option<usize> {
        match self {
            Self::BimodalSquare | Self::BimodalSquareInverted => Some(14),
            Self::ObjectRearrangement => Some(20),
            Self::Dataset => None,
        }
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where an episode came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    Demo,
    Rollout,
    /// Read from a dataset file (`EpisodeMeta::origin` says which).
    Imported,
}

/// What happened at one step, read off the simulator state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The gripper closed on the object and holds it.
    Grasped,
    /// The gripper let go of the object (`height_m` = gripper height above the support surface).
    Released,
    /// The nut came to be on a peg (`object` = "left" or "right").
    OnPeg,
    /// The object entered its target compartment.
    EnteredTarget,
}

impl EventKind {
    /// The kind's name as files spell it ("grasped", "entered_target", ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Grasped => "grasped",
            Self::Released => "released",
            Self::OnPeg => "on_peg",
            Self::EnteredTarget => "entered_target",
        }
    }
}

/// One event: at observation index `step`, `kind` happened to `object`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub step: usize,
    pub kind: EventKind,
    pub object: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f32>,
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            EventKind::Grasped => write!(f, "grasped {}", self.object),
            EventKind::Released => match self.height_m {
                Some(h) => write!(f, "released {} at {:.0} mm", self.object, h * 1000.0),
                None => write!(f, "released {}", self.object),
            },
            EventKind::OnPeg => write!(f, "nut on {} peg", self.object),
            EventKind::EnteredTarget => write!(f, "{} placed", self.object),
        }
    }
}

/// Which peg the nut is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Peg {
    Left,
    Right,
    None,
}

impl Peg {
    /// "left", "right" or "none".
    pub fn name(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Right => "right",
            Self::None => "none",
        }
    }
}

/// The per-axis facts of a rearrangement episode's final state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RearrangeOutcome {
    pub bread_placed: bool,
    pub can_placed: bool,
    /// +1 bread placed before can (or only bread), -1 can first, 0 nothing placed.
    pub order: i8,
    /// +1 placed carefully, -1 released from above the drop height, 0 never placed.
    pub bread_drop: i8,
    pub can_drop: i8,
}

impl RearrangeOutcome {
    /// Both objects placed, bread first, neither dropped.
    pub fn strict_success(&self) -> bool {
        self.bread_placed && self.can_placed && self.order > 0 && self.bread_drop > 0 && self.can_drop > 0
    }
}

/// The task-specific outcome of an episode's final state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "task", rename_all = "snake_case")]
pub enum Outcome {
    Square {
        peg: Peg,
    },
    Rearrangement(RearrangeOutcome),
    /// An imported episode: no simulator state to read an outcome from.
    Unknown,
}

/// Everything about an episode except its arrays; this is what the project index holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    pub id: String,
    pub task: TaskKind,
    pub source: Source,
    /// The seed that fixed the initial state (and the expert's choices for demos).
    pub seed: u64,
    /// Number of control steps (actions); there are `len + 1` observations and pose frames.
    pub len: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub n_bodies: usize,
    pub success: bool,
    pub outcome: Outcome,
    /// Step of the first success, if any.
    #[serde(default)]
    pub first_success_step: Option<usize>,
    #[serde(default)]
    pub events: Vec<Event>,
    #[serde(default)]
    pub policy_id: Option<String>,
    #[serde(default)]
    pub iteration: Option<u32>,
    /// Conditioning targets (sigma units per policy axis) the policy ran with.
    #[serde(default)]
    pub targets: Option<BTreeMap<String, f32>>,
    /// Expert parameters for demos (speed factor, intended mode, ...).
    #[serde(default)]
    pub expert: Option<serde_json::Value>,
    /// A short description of the mode (e.g. "left", "bread>can x2") for filters and summaries.
    #[serde(default)]
    pub mode: String,
    /// FNV-1a of the episode's arrays (observations, actions, poses), set when the episode is
    /// added to a project (empty in projects made before it existed). Labels record it.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub content_hash: String,
    /// Where an imported episode came from (None for simulated ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<Origin>,
}

/// The dataset file and episode an imported episode was read from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Origin {
    /// The file the episode's rows came from (the HDF5 file, or the parquet file).
    pub file: String,
    /// The dataset's own episode index (robomimic: N of `demo_N`; LeRobot: `episode_index`).
    pub episode_index: u64,
    /// The dataset's name for the episode (`demo_7`, `episode_000007`).
    pub key: String,
    /// Frames per second of the recording.
    pub fps: f32,
    /// The sum of the dataset's per-step rewards, where it has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_sum: Option<f32>,
    /// Where each camera's frames of this episode are (empty where there are none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraRef>,
    /// What the robot was asked to do, in the dataset's words (LeRobot's tasks of the episode,
    /// robomimic's environment name); empty where the dataset says nothing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tasks: Vec<String>,
}

impl Origin {
    /// The task words as one line ("put the red cube in the bowl; stack the cups"), None if none.
    pub fn task_words(&self) -> Option<String> {
        (!self.tasks.is_empty()).then(|| self.tasks.join("; "))
    }
}

/// Where one camera's frames of an imported episode are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraRef {
    /// The dataset's name for the camera (`agentview_image`, `observation.images.front`).
    pub name: String,
    /// The file holding the frames: the HDF5 file, or the mp4.
    pub file: String,
    /// Inside an mp4 that holds several episodes: the time of this episode's first frame, s.
    #[serde(default)]
    pub from_timestamp: f64,
    pub width: u32,
    pub height: u32,
    /// A LeRobot `image` feature: `file` is the data parquet file and this the row of the
    /// episode's first frame in it (its frames are the rows that follow, one PNG each).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row: Option<u64>,
}

/// The longest episode accepted, in steps (the tasks' horizons are below 1 000).
pub const MAX_EPISODE_LEN: usize = 1_000_000;
/// The widest observation or action, and the most bodies, accepted.
pub const MAX_DIM: usize = 4096;

impl EpisodeMeta {
    /// An episode `id` of `task` from `source` with nothing recorded yet: no steps, no outcome, no
    /// events, no policy. The one constructor: callers set what they know with struct update
    /// syntax (`EpisodeMeta { len, events, ..EpisodeMeta::new(id, task, source) }`).
    pub fn new(id: String, task: TaskKind, source: Source) -> Self {
        Self {
            id,
            task,
            source,
            seed: 0,
            len: 0,
            obs_dim: 0,
            action_dim: 0,
            n_bodies: 0,
            success: false,
            outcome: Outcome::Unknown,
            first_success_step: None,
            events: Vec::new(),
            policy_id: None,
            iteration: None,
            targets: None,
            expert: None,
            mode: String::new(),
            content_hash: String::new(),
            origin: None,
        }
    }

    /// "'ID' of LEN steps (obs D, actions A, bodies B)": what [`Self::same_shape`] compares.
    pub fn shape(&self) -> String {
        format!(
            "'{}' of {} steps (obs {}, actions {}, bodies {})",
            self.id, self.len, self.obs_dim, self.action_dim, self.n_bodies
        )
    }

    /// Whether `other` describes the same episode arrays (id and sizes): an episode file against
    /// the index or manifest that lists it.
    pub fn same_shape(&self, other: &Self) -> bool {
        (&self.id, self.len, self.obs_dim, self.action_dim, self.n_bodies)
            == (&other.id, other.len, other.obs_dim, other.action_dim, other.n_bodies)
    }

    /// Checks the sizes against the caps, and returns the lengths of the observation, action and
    /// pose arrays they imply; no product can overflow past the caps.
    pub fn check_dims(&self) -> std::result::Result<[usize; 3], String> {
        if self.len > MAX_EPISODE_LEN {
            return Err(format!("len {} is over the limit of {MAX_EPISODE_LEN} steps", self.len));
        }
        for (name, v) in [("obs_dim", self.obs_dim), ("action_dim", self.action_dim), ("n_bodies", self.n_bodies)] {
            if v > MAX_DIM {
                return Err(format!("{name} {v} is over the limit of {MAX_DIM}"));
            }
        }
        let frames = self.len + 1;
        Ok([frames * self.obs_dim, self.len * self.action_dim, frames * self.n_bodies * 7])
    }
}

/// A whole episode: metadata plus row-major arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    pub meta: EpisodeMeta,
    /// `(len + 1) x obs_dim`.
    pub observations: Vec<f32>,
    /// `len x action_dim`.
    pub actions: Vec<f32>,
    /// `(len + 1) x n_bodies x 7`: position (3) and quaternion (w, x, y, z) of every body.
    pub poses: Vec<f32>,
}

impl Episode {
    /// Observation row `t` (0..=len).
    pub fn obs(&self, t: usize) -> &[f32] {
        let d = self.meta.obs_dim;
        &self.observations[t * d..(t + 1) * d]
    }

    /// Action row `t` (0..len).
    pub fn action(&self, t: usize) -> &[f32] {
        let a = self.meta.action_dim;
        &self.actions[t * a..(t + 1) * a]
    }

    /// Pose (pos, quat wxyz) of `body` at frame `t`.
    pub fn pose(&self, t: usize, body: usize) -> &[f32] {
        let off = (t * self.meta.n_bodies + body) * 7;
        &self.poses[off..off + 7]
    }

    /// The FNV-1a hash of the arrays, as [`EpisodeMeta::content_hash`] records it.
    pub fn content_hash(&self) -> String {
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let parts = [bytes(&self.observations), bytes(&self.actions), bytes(&self.poses)];
        super::fnv1a_bytes_hex(parts.iter().map(Vec::as_slice))
    }

    /// Checks that the arrays have the sizes the metadata promises.
    pub fn check_shapes(&self) -> std::result::Result<(), String> {
        let [obs, actions, poses] = self.meta.check_dims()?;
        let want = [
            ("observations", self.observations.len(), obs),
            ("actions", self.actions.len(), actions),
            ("poses", self.poses.len(), poses),
        ];
        for (name, got, expected) in want {
            if got != expected {
                return Err(format!("{name} has {got} values, metadata implies {expected}"));
            }
        }
        Ok(())
    }
}
