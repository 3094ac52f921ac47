//! Training samples for the policy: for every step t of every episode, the observation frames
//! (t - n_obs + 1 .. t, the first frame repeated before the start), the next `horizon` actions
//! (the last action repeated past the end), a conditioning vector and a weight.
//!
//! Positions in the chunk are taken relative to the grip point at t, so the network predicts
//! where the hand goes next rather than absolute coordinates; every (chunk step, action dim) is
//! standardised with statistics from the data, saved with the model.

use serde::{Deserialize, Serialize};

use crate::data::{Episode, EventKind, TaskKind};
use crate::{Error, Result};

/// Control steps per unit of the episode-clock input.
pub const CLOCK_SCALE: f32 = 250.0;
/// Smallest spread an observation value is scaled by (metres, quaternion units): values that
/// hardly vary in the data (the nut's tilt) are not blown up by a near-zero spread.
pub const OBS_STD_FLOOR: f32 = 0.01;
/// Normalised observation values are clipped to +/- this, so a state far outside the data
/// cannot drive the network to extreme outputs.
pub const OBS_CLIP: f32 = 10.0;

/// What the network reads besides the observation frames.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Inputs {
    /// The episode's control step (the episode clock).
    pub clock: bool,
    /// The clock input counts the control steps the gripper has been commanded closed in a row
    /// before this one ([`grip_timer`]) instead of the episode's step: it tells a grasp-and-wait
    /// that has just begun from one that has lasted, without showing past motion.
    pub grip_timer: bool,
    /// Each observation value is clamped to its range over the training episodes
    /// ([`Normalizer::obs_range`]) before it is normalised.
    pub clamp: bool,
}

/// The grip timer after one more action: one more if the action closed the gripper (`grip` > 0,
/// the simulator's rule), else 0. Training data and the rollout controller both count with it.
pub fn grip_timer_after(timer: usize, grip: f32) -> usize {
    if grip > 0.0 { timer + 1 } else { 0 }
}

/// Per step t of an episode of `len` actions (0..=len), how many of the actions just before t
/// closed the gripper in a row: 0 after an open command, n after n close commands.
pub fn grip_timer(grip: impl Fn(usize) -> f32, len: usize) -> Vec<usize> {
    let mut timer = vec![0usize; len + 1];
    for t in 1..=len {
        timer[t] = grip_timer_after(timer[t - 1], grip(t - 1));
    }
    timer
}

/// A fixed place in the world the policy measures an object from (a peg, a target bin): the
/// policy's input gains the object's (x, y) minus the place, so "how far is the nut from the
/// right peg" is one input rather than a difference the network must learn to take between
/// an absolute position and a constant it never sees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Anchor {
    /// Where the object's world position sits in the observation.
    pub offset: usize,
    pub xy: [f32; 2],
}

/// The pegs' (x, y) and the centres of the bread's and the can's target compartments, as the
/// simulator places them (a test keeps the two in step; the policy also builds without it).
pub const PEG_LEFT_XY: [f32; 2] = [0.23, 0.10];
pub const PEG_RIGHT_XY: [f32; 2] = [0.23, -0.10];
pub const BREAD_TARGET_XY: [f32; 2] = [0.1975, 0.1575];
pub const CAN_TARGET_XY: [f32; 2] = [0.1975, 0.4025];

/// The anchors of a task: the nut from both pegs; bread and can from their target compartments.
pub fn task_anchors(task: TaskKind) -> Vec<Anchor> {
    match task {
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => {
            vec![Anchor { offset: 0, xy: PEG_LEFT_XY }, Anchor { offset: 0, xy: PEG_RIGHT_XY }]
        }
        TaskKind::ObjectRearrangement => {
            vec![Anchor { offset: 0, xy: BREAD_TARGET_XY }, Anchor { offset: 10, xy: CAN_TARGET_XY }]
        }
        TaskKind::Dataset => Vec::new(),
    }
}

/// Where each graspable object's world position sits in the observation, with its name in the
/// episode events (in the order of `TaskKind::grip_relative_obs_offsets`).
pub fn task_objects(task: TaskKind) -> &'static [(usize, &'static str)] {
    match task {
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => &[(0, "nut")],
        TaskKind::ObjectRearrangement => &[(0, "bread"), (10, "can")],
        TaskKind::Dataset => &[],
    }
}

/// Normalisation of observations and action chunks, computed from the training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub obs_mean: Vec<f32>,
    pub obs_std: Vec<f32>,
    /// Per (chunk step, action dim), row-major.
    pub act_mean: Vec<f32>,
    pub act_std: Vec<f32>,
    /// Where the grip point sits in the observation; None for an imported dataset, whose
    /// actions are then predicted as they are (not relative to a grip point) and whose hand is
    /// never perturbed.
    pub grip_offset: Option<usize>,
    /// Where object positions relative to the grip point sit (moved with a perturbed hand).
    #[serde(default)]
    pub relative_offsets: Vec<usize>,
    /// Places objects are measured from; their (x, y) differences follow each frame's values
    /// (`obs_mean` and `obs_std` cover both).
    #[serde(default)]
    pub anchors: Vec<Anchor>,
    /// Where graspable objects' world positions sit (a perturbed hand carries the held one).
    #[serde(default)]
    pub object_offsets: Vec<usize>,
    /// (min, max) of each value of a frame with its anchor differences over the training
    /// episodes, widened by [`OBS_RANGE_MARGIN`]; values are clamped to it (empty: no clamp).
    /// A value the network never saw vary, such as the nut's tilt, then cannot drive it off
    /// its data.
    #[serde(default)]
    pub obs_range: Vec<[f32; 2]>,
}

impl Normalizer {
    /// The network's view of the observation frames (oldest first): each frame standardised,
    /// concatenated. (Frame differences standardised to unit scale were tried: the policy then
    /// copies the previous velocity instead of reading where the nut is, and drifts off.)
    /// Then, with `step`, the clock input (the grip timer) divided by [`CLOCK_SCALE`].
    pub fn obs_input(&self, frames: &[&[f32]], step: Option<usize>) -> Vec<f32> {
        let mut out = Vec::with_capacity(frames.len() * self.obs_mean.len() + 1);
        for f in frames {
            let f = self.with_anchors(f);
            out.extend(f.iter().zip(&self.obs_mean).zip(&self.obs_std).enumerate().map(|(i, ((x, m), s))| {
                let x = self.obs_range.get(i).map_or(*x, |[lo, hi]| x.clamp(*lo, *hi));
                ((x - m) / s).clamp(-OBS_CLIP, OBS_CLIP)
            }));
        }
        if let Some(t) = step {
            out.push(t as f32 / CLOCK_SCALE);
        }
        out
    }

    /// A raw frame followed by each anchor's (x, y) difference.
    pub fn with_anchors(&self, frame: &[f32]) -> Vec<f32> {
        with_anchors(&self.anchors, frame)
    }

    /// A normalised chunk back to absolute actions (the simulated tasks' four values each),
    /// given the latest observation.
    pub fn chunk_to_actions(&self, x: &[f32], obs: &[f32], action_dim: usize) -> Vec<[f32; 4]> {
        self.chunk_to_rows(x, obs, action_dim)
            .into_iter()
            .map(|r| std::array::from_fn(|d| r.get(d).copied().unwrap_or(0.0)))
            .collect()
    }

    /// Which values of a chunk guidance (`PolicyConfig::guidance`) extrapolates: the hand's
    /// position (the first three values of each action) where actions are relative to the grip
    /// point, every value otherwise. The gripper's command is left to the target alone: guided,
    /// it opens over the peg before the nut is in line (Bimodal Square, docs/notebook.md).
    pub fn guided_values(&self, action_dim: usize) -> impl Fn(usize) -> bool + use<> {
        let positions_only = self.grip_offset.is_some();
        move |i| !positions_only || i % action_dim < 3
    }

    /// A normalised chunk back to actions of `action_dim` values each, given the latest
    /// observation (absolute where the policy predicts relative to a grip point).
    pub fn chunk_to_rows(&self, x: &[f32], obs: &[f32], action_dim: usize) -> Vec<Vec<f32>> {
        let g = self.grip_offset;
        x.chunks(action_dim)
            .enumerate()
            .map(|(j, a)| {
                let mut out = vec![0f32; action_dim];
                for d in 0..action_dim {
                    let i = j * action_dim + d;
                    out[d] = a[d] * self.act_std[i] + self.act_mean[i];
                    if let Some(g) = g
                        && d < 3
                    {
                        out[d] += obs[g + d];
                    }
                }
                out
            })
            .collect()
    }
}

/// Flattened samples ready for batching.
pub struct PolicyData {
    /// (N, obs_width): the normalised frames (the first `frames_width` values), then the
    /// clock (see [`Inputs`]).
    pub obs: Vec<f32>,
    /// (N, horizon * action_dim), normalised.
    pub chunks: Vec<f32>,
    /// (N, cond_dim).
    pub cond: Vec<f32>,
    /// (N,) sample weights (1 unless a method weights samples).
    pub weights: Vec<f32>,
    /// (N,) index into `task_objects` of the object held in the sample's latest frame.
    pub held: Vec<Option<u8>>,
    pub norm: Normalizer,
    pub n: usize,
    pub obs_width: usize,
    pub frames_width: usize,
    pub chunk_width: usize,
    pub cond_dim: usize,
}

/// What the conditioning and weight of the samples of one episode are.
pub struct EpisodeCond {
    /// One vector for the whole episode, or one per step (len rows of cond_dim).
    pub per_step: Vec<Vec<f32>>,
    pub weight: f32,
}

impl PolicyData {
    /// Builds the samples of `episodes` with `cond[i]` for episode i.
    pub fn build(
        episodes: &[Episode],
        cond: &[EpisodeCond],
        task: TaskKind,
        n_obs: usize,
        horizon: usize,
        cond_dim: usize,
        inputs: &Inputs,
    ) -> Result<Self> {
        let first =
            episodes.first().ok_or_else(|| Error::NothingToTrain("no episodes to train the policy on".into()))?;
        let (obs_dim, act_dim) = (first.meta.obs_dim, first.meta.action_dim);
        let grip_offset = task.grip_obs_offset();
        if grip_offset.is_none() && inputs.grip_timer {
            return Err(Error::Invalid(format!(
                "{task}: the grip timer reads the grip point of a simulated task's \
                 observation, which an imported dataset does not have"
            )));
        }
        if grip_offset.is_some_and(|g| g + 3 > obs_dim) {
            return Err(Error::Invalid(format!("{task}: {obs_dim}-D observations have no grip point")));
        }
        for (e, c) in episodes.iter().zip(cond) {
            if e.meta.obs_dim != obs_dim || e.meta.action_dim != act_dim {
                return Err(Error::Invalid(format!(
                    "episode {}: {}-D observations / {}-D actions, the others have {obs_dim} / {act_dim}",
                    e.meta.id, e.meta.obs_dim, e.meta.action_dim
                )));
            }
            if c.per_step.iter().any(|v| v.len() != cond_dim) || c.per_step.is_empty() {
                return Err(Error::episode(e.meta.id.clone(), format!("conditioning is not {cond_dim}-D")));
            }
        }
        let chunk_width = horizon * act_dim;
        let anchors = task_anchors(task);
        if anchors.iter().any(|a| a.offset + 2 > obs_dim) {
            return Err(Error::Invalid(format!("{task}: {obs_dim}-D observations lack the object positions")));
        }
        let (obs_mean, obs_std, obs_range) = obs_stats(episodes, &anchors);
        let mut norm = Normalizer {
            obs_mean,
            obs_std,
            act_mean: Vec::new(),
            act_std: Vec::new(),
            grip_offset,
            relative_offsets: task.grip_relative_obs_offsets().to_vec(),
            object_offsets: task_objects(task).iter().map(|o| o.0).collect(),
            obs_range: if inputs.clamp { obs_range } else { Vec::new() },
            anchors,
        };
        let frames_width = n_obs * norm.obs_mean.len();
        let obs_width = frames_width + usize::from(inputs.clock);
        let (mut obs, mut chunks, mut conds, mut weights) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut held = Vec::new();
        for (e, c) in episodes.iter().zip(cond) {
            let len = e.meta.len;
            if len == 0 {
                continue;
            }
            let holding = held_per_step(e, task);
            let timer = if inputs.grip_timer { grip_timer(|t| e.action(t)[3], len) } else { Vec::new() };
            for (t, &h) in holding.iter().take(len).enumerate() {
                held.push(h);
                let frames: Vec<&[f32]> = (0..n_obs).map(|k| e.obs((t + k + 1).saturating_sub(n_obs))).collect();
                let clock = if inputs.grip_timer { timer[t] } else { t };
                obs.extend(norm.obs_input(&frames, inputs.clock.then_some(clock)));
                // Chunks relative to the grip point where there is one; as they are otherwise.
                let grip = grip_offset.map_or([0.0; 3], |g| [e.obs(t)[g], e.obs(t)[g + 1], e.obs(t)[g + 2]]);
                for j in 0..horizon {
                    let a = e.action((t + j).min(len - 1));
                    for (d, v) in a.iter().enumerate() {
                        chunks.push(if d < 3 { v - grip[d] } else { *v });
                    }
                }
                let z = if c.per_step.len() == 1 { &c.per_step[0] } else { &c.per_step[t.min(c.per_step.len() - 1)] };
                conds.extend_from_slice(z);
                weights.push(c.weight);
            }
        }
        let n = weights.len();
        let (act_mean, act_std) = column_stats(&chunks, chunk_width, 1e-3);
        norm.act_mean = act_mean;
        norm.act_std = act_std;
        for row in chunks.chunks_mut(chunk_width) {
            for ((x, m), s) in row.iter_mut().zip(&norm.act_mean).zip(&norm.act_std) {
                *x = (*x - m) / s;
            }
        }
        Ok(Self { obs, chunks, cond: conds, weights, held, norm, n, obs_width, frames_width, chunk_width, cond_dim })
    }
}

/// For every observation index 0..=len: the object held then (grasped at an earlier step and not
/// released since), from the episode's events.
fn held_per_step(e: &Episode, task: TaskKind) -> Vec<Option<u8>> {
    let objects = task_objects(task);
    let mut out = vec![None; e.meta.len + 1];
    let mut events: Vec<_> = e.meta.events.iter().collect();
    events.sort_by_key(|ev| ev.step);
    let mut now = None;
    let mut next = 0;
    for (t, slot) in out.iter_mut().enumerate() {
        while next < events.len() && events[next].step < t {
            let ev = events[next];
            match ev.kind {
                EventKind::Grasped => {
                    now = objects.iter().position(|o| o.1 == ev.object).and_then(|i| u8::try_from(i).ok());
                }
                EventKind::Released => now = None,
                _ => {}
            }
            next += 1;
        }
        *slot = now;
    }
    out
}

fn with_anchors(anchors: &[Anchor], frame: &[f32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(frame.len() + 2 * anchors.len());
    out.extend_from_slice(frame);
    for a in anchors {
        out.extend([frame[a.offset] - a.xy[0], frame[a.offset + 1] - a.xy[1]]);
    }
    out
}

/// Per input value (observation and anchor differences) over every frame: mean and spread, and
/// (min, max) widened by [`OBS_RANGE_MARGIN`] of the spread between them.
fn obs_stats(episodes: &[Episode], anchors: &[Anchor]) -> (Vec<f32>, Vec<f32>, Vec<[f32; 2]>) {
    let mut frames = Vec::new();
    let mut width = 0;
    for e in episodes {
        for t in 0..=e.meta.len {
            let f = with_anchors(anchors, e.obs(t));
            width = f.len();
            frames.extend(f);
        }
    }
    let mut range: Vec<[f32; 2]> = frames.get(..width).unwrap_or_default().iter().map(|&x| [x, x]).collect();
    for row in frames.chunks_exact(width.max(1)) {
        for (r, &x) in range.iter_mut().zip(row) {
            *r = [r[0].min(x), r[1].max(x)];
        }
    }
    for r in &mut range {
        let m = OBS_RANGE_MARGIN * (r[1] - r[0]);
        *r = [r[0] - m, r[1] + m];
    }
    let (mean, std) = column_stats(&frames, width, OBS_STD_FLOOR);
    (mean, std, range)
}

/// How far [`Normalizer::obs_range`] reaches beyond the data, as a share of the data's own
/// spread on each side: a position the rollouts carry a little past the demos' extremes stays
/// as it is, a value that never varied in the data (the nut's tilt) stays pinned.
pub const OBS_RANGE_MARGIN: f32 = 0.25;

/// Mean and standard deviation (at least `floor`) of each of `width` columns.
fn column_stats(rows: &[f32], width: usize, floor: f32) -> (Vec<f32>, Vec<f32>) {
    let n = (rows.len() / width.max(1)).max(1) as f64;
    let mut mean = vec![0f64; width];
    for row in rows.chunks(width) {
        for (m, x) in mean.iter_mut().zip(row) {
            *m += f64::from(*x);
        }
    }
    for m in &mut mean {
        *m /= n;
    }
    let mut var = vec![0f64; width];
    for row in rows.chunks(width) {
        for ((v, m), x) in var.iter_mut().zip(&mean).zip(row) {
            *v += (f64::from(*x) - m).powi(2);
        }
    }
    let std = var.iter().map(|v| ((v / n).sqrt() as f32).max(floor)).collect();
    (mean.iter().map(|m| *m as f32).collect(), std)
}
