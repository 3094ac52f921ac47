//! Recording a task run into an [`Episode`], and the loop that drives a task with any controller.

use super::{ACTION_DIM, StepResult, Task};
use crate::data::{Episode, EpisodeMeta, Event, Source};

/// Accumulates observations, actions, poses and events while a task runs.
pub struct EpisodeRecorder {
    obs: Vec<f32>,
    actions: Vec<f32>,
    poses: Vec<f32>,
    events: Vec<Event>,
    obs_dim: usize,
    n_bodies: usize,
    len: usize,
}

impl EpisodeRecorder {
    /// Starts recording right after `reset` (records the first observation and poses).
    pub fn start(task: &dyn Task, first_obs: &[f32]) -> Self {
        Self {
            obs: first_obs.to_vec(),
            actions: Vec::new(),
            poses: task.body_poses(),
            events: Vec::new(),
            obs_dim: task.obs_dim(),
            n_bodies: task.n_bodies(),
            len: 0,
        }
    }

    /// Records one step: the action taken and what it produced.
    pub fn record(&mut self, task: &dyn Task, action: &[f32], step: &StepResult) {
        self.actions.extend_from_slice(&action[..ACTION_DIM]);
        self.obs.extend_from_slice(&step.obs);
        self.poses.extend(task.body_poses());
        self.events.extend(step.events.iter().cloned());
        self.len += 1;
    }

    /// Steps recorded so far.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True before the first step.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Finishes the episode with the task's final outcome.
    pub fn finish(self, task: &dyn Task, id: String, source: Source, seed: u64) -> Episode {
        let meta = EpisodeMeta {
            seed,
            len: self.len,
            obs_dim: self.obs_dim,
            action_dim: ACTION_DIM,
            n_bodies: self.n_bodies,
            success: task.success(),
            outcome: task.outcome(),
            first_success_step: task.first_success_step(),
            events: self.events,
            ..EpisodeMeta::new(id, task.kind().data_task(), source)
        };
        Episode { meta, observations: self.obs, actions: self.actions, poses: self.poses }
    }
}

/// Resets `task` with `seed` and runs `controller` until it returns `None` or `max_steps` pass.
/// The controller sees the task (read-only) and the latest observation.
pub fn run_episode(
    task: &mut dyn Task,
    seed: u64,
    max_steps: usize,
    mut controller: impl FnMut(&dyn Task, &[f32]) -> Option<[f32; ACTION_DIM]>,
) -> EpisodeRecorder {
    let mut obs = task.reset(seed);
    let mut rec = EpisodeRecorder::start(task, &obs);
    while rec.len() < max_steps {
        let Some(action) = controller(task, &obs) else { break };
        let step = task.step(&action);
        rec.record(task, &action, &step);
        obs = step.obs;
    }
    rec
}
