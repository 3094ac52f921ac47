//! Seeded policy rollouts recorded as episodes.

use std::collections::{BTreeMap, VecDeque};

use crate::data::{Episode, Outcome, Peg, Source, TaskKind};
use crate::policy::{FlowPolicy, Sampling, Target};
use crate::rng::Rng;
use crate::sim::{ACTION_DIM, EpisodeRecorder, Task, make_task};
use crate::{Error, Result};

/// Steps a rollout goes on after the task is settled (as the demos do), then it stops.
pub fn settle_steps() -> usize {
    20
}

/// The seed of evaluation episode `index` (its own stream; never a demo seed).
pub fn eval_seed(base: u64, index: usize) -> u64 {
    Rng::derive(base, 0xE7A1_0000 + index as u64).next_u64()
}

/// Drives a task with a policy: plans a chunk, executes `n_exec` of its actions, plans again.
/// A new target set with [`Self::set_target`] is used from the next plan on.
pub struct PolicyController<'a> {
    policy: &'a FlowPolicy,
    target: Vec<f32>,
    queue: VecDeque<[f32; ACTION_DIM]>,
    /// The latest observations, oldest first (the first one repeated before the start).
    history: VecDeque<Vec<f32>>,
    rng: Rng,
    /// Temperature and guidance of the next chunks (the policy's saved ones at first).
    sampling: Sampling,
    /// Chunks planned so far.
    pub chunks: usize,
    /// Actions returned so far (the episode's control step).
    steps: usize,
    /// Close commands returned in a row just before this step (the grip timer).
    closed_for: usize,
}

impl<'a> PolicyController<'a> {
    /// A controller for one episode; `seed` fixes the sampling noise.
    pub fn new(policy: &'a FlowPolicy, target: &Target, seed: u64) -> Result<Self> {
        let k = policy.config.axes.len();
        if target.values.len() != k {
            return Err(Error::model(
                "the policy",
                format!("it has {k} axes, the target {} values", target.values.len()),
            ));
        }
        Ok(Self {
            policy,
            target: target.values.clone(),
            queue: VecDeque::new(),
            history: VecDeque::new(),
            rng: Rng::derive(seed, 0x901C_0000),
            sampling: policy.sampling(),
            chunks: 0,
            steps: 0,
            closed_for: 0,
        })
    }

    /// Replaces the target; it applies at the next chunk boundary.
    pub fn set_target(&mut self, target: &Target) {
        if target.values.len() == self.target.len() {
            self.target.clone_from(&target.values);
        }
    }

    /// The target the next chunk will be planned with.
    pub fn target(&self) -> &[f32] {
        &self.target
    }

    /// Replaces the temperature and guidance (checked); they apply at the next chunk boundary.
    pub fn set_sampling(&mut self, sampling: Sampling) -> Result<()> {
        self.sampling = sampling.check()?;
        Ok(())
    }

    /// The temperature and guidance the next chunk will be sampled with.
    pub fn sampling(&self) -> Sampling {
        self.sampling
    }

    /// The action for the latest observation.
    pub fn act(&mut self, obs: &[f32]) -> Result<[f32; ACTION_DIM]> {
        let want = self.policy.config.net.obs_dim;
        if obs.len() != want {
            return Err(Error::model(
                "the policy",
                format!("it reads {want}-value observations, this one has {}", obs.len()),
            ));
        }
        let n_obs = self.policy.config.net.frames_needed();
        while self.history.len() < n_obs {
            self.history.push_back(obs.to_vec());
        }
        self.history.push_back(obs.to_vec());
        while self.history.len() > n_obs {
            self.history.pop_front();
        }
        if self.queue.is_empty() {
            let frames: Vec<&[f32]> = self.history.iter().map(Vec::as_slice).collect();
            // The clock input: the episode's step, or the grip timer for a policy trained on it.
            let clock = if self.policy.config.net.grip_timer { self.closed_for } else { self.steps };
            let chunk = self.policy.sample_chunk_with(&frames, clock, &self.target, self.sampling, &mut self.rng)?;
            self.queue.extend(chunk.into_iter().take(self.policy.config.n_exec));
            self.chunks += 1;
        }
        self.steps += 1;
        let action = self.queue.pop_front().ok_or_else(|| Error::Internal("the policy planned an empty chunk"))?;
        self.closed_for = crate::policy::grip_timer_after(self.closed_for, action[3]);
        Ok(action)
    }
}

/// Whether the task has reached a state nothing more happens in (nut on a peg; both objects placed).
fn settled(outcome: Outcome) -> bool {
    match outcome {
        Outcome::Square { peg } => peg != Peg::None,
        Outcome::Rearrangement(r) => r.bread_placed && r.can_placed,
        Outcome::Unknown => false,
    }
}

/// What a rollout records besides its seed.
pub struct RolloutOptions<'a> {
    pub id: String,
    pub policy_id: &'a str,
    /// Axis names for the recorded targets.
    pub axes: &'a [String],
}

/// Runs one seeded rollout until the horizon or [`settle_steps`] after the task settles.
/// `schedule(step, task)` may return a new target, applied at the next chunk boundary.
pub fn run_rollout(
    task: &mut dyn Task,
    policy: &FlowPolicy,
    seed: u64,
    target: &Target,
    schedule: &mut dyn FnMut(usize, &dyn Task) -> Option<Target>,
    opts: &RolloutOptions<'_>,
) -> Result<Episode> {
    check_fits(policy, task)?;
    let mut ctrl = PolicyController::new(policy, target, seed)?;
    let mut obs = task.reset(seed);
    let mut rec = EpisodeRecorder::start(task, &obs);
    let mut changes: Vec<(usize, Vec<f32>)> = Vec::new();
    let mut settled_for = 0;
    while rec.len() < task.horizon() && settled_for < settle_steps() {
        if let Some(t) = schedule(rec.len(), task) {
            ctrl.set_target(&t);
            changes.push((rec.len(), t.values.clone()));
        }
        let action = ctrl.act(&obs)?;
        let step = task.step(&action);
        rec.record(task, &action, &step);
        obs = step.obs;
        settled_for = if settled(task.outcome()) { settled_for + 1 } else { 0 };
    }
    let mut ep = rec.finish(task, opts.id.clone(), Source::Rollout, seed);
    ep.meta.policy_id = Some(opts.policy_id.to_owned());
    ep.meta.targets = Some(named(opts.axes, &target.values));
    task.kind().name().clone_into(&mut ep.meta.mode);
    if !changes.is_empty() {
        let log: Vec<serde_json::Value> =
            changes.iter().map(|(s, v)| serde_json::json!({ "step": s, "targets": named(opts.axes, v) })).collect();
        ep.meta.expert = Some(serde_json::json!({ "target_changes": log }));
    }
    Ok(ep)
}

fn named(axes: &[String], values: &[f32]) -> BTreeMap<String, f32> {
    axes.iter().cloned().zip(values.iter().copied()).collect()
}

fn check_fits(policy: &FlowPolicy, task: &dyn Task) -> Result<()> {
    let cfg = &policy.config;
    if cfg.task != task.kind().data_task() || cfg.net.obs_dim != task.obs_dim() {
        return Err(Error::model(
            "the policy",
            format!(
                "it was trained on {} ({}-D observations); the task {} has {}-D observations",
                cfg.task,
                cfg.net.obs_dim,
                task.kind(),
                task.obs_dim()
            ),
        ));
    }
    Ok(())
}

/// What [`evaluate`] runs.
pub struct EvalSpec<'a> {
    pub kind: TaskKind,
    pub episodes: usize,
    pub target: &'a Target,
    /// Evaluation seeds are [`eval_seed`]`(seed_base, i)`.
    pub seed_base: u64,
    /// Episode ids are `<prefix>-<index>`.
    pub prefix: &'a str,
}

/// Runs the rollouts of `spec` with `policy` on as many threads as the current rayon pool has
/// (`RAYON_NUM_THREADS`; one in the experiment's job pools), each with its own simulator:
/// each episode depends only on its seed, so the episodes are the same on any number of threads.
/// `progress` is called on the calling thread as episodes finish; the result is in index order.
pub fn evaluate(
    policy: &FlowPolicy,
    policy_id: &str,
    spec: &EvalSpec<'_>,
    progress: &mut dyn FnMut(usize, &Episode),
) -> Result<Vec<Episode>> {
    let (n, target, seed_base, prefix) = (spec.episodes, spec.target, spec.seed_base, spec.prefix);
    let _span = tracing::info_span!("evaluate", policy = policy_id, task = spec.kind.name(), episodes = n).entered();
    let axes = &policy.config.axes;
    let one = |task: &mut dyn Task, i: usize| {
        let opts = RolloutOptions { id: format!("{prefix}-{i:03}"), policy_id, axes };
        run_rollout(task, policy, eval_seed(seed_base, i), target, &mut |_, _| None, &opts)
    };
    let workers = rayon::current_num_threads().clamp(1, n.max(1));
    if workers == 1 {
        // On the calling thread, as the experiment's one-thread job pools want it.
        let mut task = make_task(spec.kind)?;
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let ep = one(task.as_mut(), i)?;
            progress(i, &ep);
            out.push(ep);
        }
        return Ok(out);
    }
    let mut slots: Vec<Option<Episode>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| -> Result<()> {
        let (tx, rx) = std::sync::mpsc::channel::<Result<(usize, Episode)>>();
        for w in 0..workers {
            let tx = tx.clone();
            let one = &one;
            // Each worker's matrix products stay on its own thread (the workers already use
            // every thread the pool has).
            s.spawn(move || {
                crate::matmul::serial(|| {
                    let mut task = match make_task(spec.kind) {
                        Ok(t) => t,
                        Err(e) => {
                            let _ = tx.send(Err(e));
                            return;
                        }
                    };
                    for i in (w..n).step_by(workers) {
                        let r = one(task.as_mut(), i);
                        let failed = r.is_err();
                        // A closed channel: the caller stopped at another worker's error.
                        if tx.send(r.map(|ep| (i, ep))).is_err() || failed {
                            return;
                        }
                    }
                });
            });
        }
        drop(tx);
        for r in rx {
            let (i, ep) = r?;
            progress(i, &ep);
            slots[i] = Some(ep);
        }
        Ok(())
    })?;
    slots
        .into_iter()
        .enumerate()
        .map(|(i, e)| e.ok_or_else(|| Error::Invalid(format!("evaluation episode {i} was not run"))))
        .collect()
}
