//! The steering worker thread: steps the task with the policy on a real-time clock, applies
//! commands between steps, scores the episode with the reward model as it unfolds, streams it to
//! Rerun when asked, and publishes a snapshot after every step.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use fpl_core::data::{Episode, Outcome, Peg, Source, now_unix_ms};
use fpl_core::eval::PolicyController;
use fpl_core::policy::{FlowPolicy, Sampling, Target};
use fpl_core::record::Recorder;
use fpl_core::reward::{CondKey, Sequences};
use fpl_core::sim::{CONTROL_HZ, EpisodeRecorder, Task};

use super::{Command, EpisodeEnd, LiveState, SteerSetup, lock};
use crate::render::{FrameInstances, OrbitCamera, SceneRenderer, frame_instances, headless_device, render_to_image};

/// Size of the images sent to Rerun (one per chunk).
const IMAGE_PX: [u32; 2] = [320, 240];

/// One episode in progress.
struct Run<'p> {
    ctrl: PolicyController<'p>,
    rec: Option<EpisodeRecorder>,
    obs: Vec<f32>,
    /// Every observation so far, flattened (for the reward model).
    all_obs: Vec<f32>,
    seed: u64,
    first_target: Vec<f32>,
    changes: Vec<(usize, Vec<f32>)>,
    settled_for: usize,
    step: usize,
    done: bool,
}

impl<'p> Run<'p> {
    fn new(task: &mut dyn Task, policy: &'p FlowPolicy, seed: u64, target: &[f32]) -> Result<Self, String> {
        let ctrl =
            PolicyController::new(policy, &Target { values: target.to_vec() }, seed).map_err(|e| e.to_string())?;
        let obs = task.reset(seed);
        let rec = EpisodeRecorder::start(task, &obs);
        Ok(Self {
            ctrl,
            rec: Some(rec),
            all_obs: obs.clone(),
            obs,
            seed,
            first_target: target.to_vec(),
            changes: Vec::new(),
            settled_for: 0,
            step: 0,
            done: false,
        })
    }
}

fn settled(outcome: Outcome) -> bool {
    match outcome {
        Outcome::Square { peg } => peg != Peg::None,
        Outcome::Rearrangement(r) => r.bread_placed && r.can_placed,
        Outcome::Unknown => false,
    }
}

/// Renders the scene for Rerun on a device of its own (made at first use).
struct Images {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: SceneRenderer,
}

impl Images {
    fn new() -> Result<Self, String> {
        let (device, queue) = headless_device().map_err(|e| format!("{e:#}"))?;
        let renderer = SceneRenderer::new(&device);
        Ok(Self { device, queue, renderer })
    }

    fn render(&self, frame: &FrameInstances) -> Result<image::RgbaImage, String> {
        render_to_image(&self.device, &self.queue, &self.renderer, frame, &OrbitCamera::default(), IMAGE_PX)
            .map_err(|e| format!("{e:#}"))
    }
}

struct Worker<'a> {
    setup: &'a SteerSetup,
    state: &'a Mutex<LiveState>,
    ctx: Option<&'a egui::Context>,
    recorder: Option<Recorder>,
    images: Option<Result<Images, String>>,
    rate: VecDeque<Instant>,
}

/// The thread's body: runs until the UI drops its end of the channel.
pub(super) fn run(
    setup: &SteerSetup,
    state: &Mutex<LiveState>,
    rx: &Receiver<Command>,
    seed: u64,
    target: Vec<f32>,
    ctx: Option<&egui::Context>,
) {
    let mut task = match fpl_core::sim::make_task(setup.kind) {
        Ok(t) => t,
        Err(e) => {
            lock(state).error = Some(format!("cannot build the task: {e}"));
            return;
        }
    };
    let policy: &FlowPolicy = &setup.policy;
    let mut w = Worker { setup, state, ctx, recorder: None, images: None, rate: VecDeque::new() };
    let mut target = target;
    let mut sampling = policy.sampling();
    let Some(mut ep) = w.new_run(task.as_mut(), policy, seed, &target, sampling) else { return };
    let (mut running, mut speed) = (false, 1.0_f64);
    let mut next = Instant::now();
    loop {
        let now = Instant::now();
        let timeout =
            if running && !ep.done { next.saturating_duration_since(now) } else { Duration::from_millis(100) };
        match rx.recv_timeout(timeout) {
            Ok(Command::Run) => {
                running = true;
                next = Instant::now();
            }
            Ok(Command::Pause) => running = false,
            Ok(Command::Step) if !running && !ep.done => w.step(task.as_mut(), &mut ep),
            Ok(Command::Step) => {}
            Ok(Command::Reset(seed)) => {
                running = false;
                if w.recorder.is_some() {
                    w.set_rerun(false);
                    w.set_rerun(true);
                }
                match w.new_run(task.as_mut(), policy, seed, &target, sampling) {
                    Some(r) => ep = r,
                    None => return,
                }
            }
            Ok(Command::Target(values)) => {
                ep.ctrl.set_target(&Target { values: values.clone() });
                ep.changes.push((ep.step, values.clone()));
                lock(state).targets.push((ep.step, values.clone()));
                w.log_targets(ep.step, &values);
                target = values;
            }
            Ok(Command::Sampling(s)) => match ep.ctrl.set_sampling(s) {
                Ok(()) => {
                    sampling = s;
                    lock(state).sampling.push((ep.step, s));
                    w.log_sampling(ep.step, s);
                }
                Err(e) => lock(state).error = Some(e.to_string()),
            },
            Ok(Command::Speed(s)) => speed = s.clamp(0.05, 64.0),
            Ok(Command::Rerun(on)) => {
                w.set_rerun(on);
                if on && let Some(r) = &w.recorder {
                    drop(r.log_scene(&setup.scene));
                    w.log_targets(ep.step, &target);
                    w.log_sampling(ep.step, sampling);
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                if running && !ep.done && Instant::now() >= next {
                    w.step(task.as_mut(), &mut ep);
                    next += Duration::from_secs_f64(1.0 / (CONTROL_HZ * speed));
                    // Fell far behind (a slow machine): keep time from now instead of rushing.
                    if next + Duration::from_millis(250) < Instant::now() {
                        next = Instant::now();
                    }
                }
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let mut s = lock(state);
        s.running = running && !ep.done;
        s.speed = speed;
    }
    if let Some(r) = w.recorder.take() {
        drop(r.finish());
    }
}

impl Worker<'_> {
    fn publish(&self, f: impl FnOnce(&mut LiveState)) {
        f(&mut lock(self.state));
        if let Some(ctx) = self.ctx {
            ctx.request_repaint();
        }
    }

    fn new_run<'p>(
        &mut self,
        task: &mut dyn Task,
        policy: &'p FlowPolicy,
        seed: u64,
        target: &[f32],
        sampling: Sampling,
    ) -> Option<Run<'p>> {
        match Run::new(task, policy, seed, target).and_then(|mut run| {
            run.ctrl.set_sampling(sampling).map_err(|e| e.to_string())?;
            Ok(run)
        }) {
            Ok(run) => {
                let poses = task.body_poses();
                let k = self.setup.reward.as_ref().map_or(0, |r| r.stats.axes.len());
                self.publish(|s| {
                    let (rerun, speed) = (s.rerun.take(), s.speed);
                    *s = LiveState {
                        seed,
                        poses,
                        speed,
                        rerun,
                        targets: vec![(0, target.to_vec())],
                        sampling: vec![(0, sampling)],
                        rewards: vec![Vec::new(); k],
                        ..LiveState::default()
                    };
                });
                if let Some(r) = &self.recorder {
                    drop(r.log_scene(&self.setup.scene));
                }
                self.log_targets(0, target);
                self.log_sampling(0, sampling);
                Some(run)
            }
            Err(e) => {
                self.publish(|s| s.error = Some(format!("cannot start the episode: {e}")));
                None
            }
        }
    }

    fn set_rerun(&mut self, on: bool) {
        if !on {
            if let Some(r) = self.recorder.take() {
                drop(r.finish());
            }
            self.publish(|s| s.rerun = None);
            return;
        }
        if self.recorder.is_some() {
            return;
        }
        let file = self.setup.root.join("recordings").join(format!("steer-{}.rrd", now_unix_ms()));
        let msg = match fpl_core::record::Recorder::live(fpl_core::record::DEFAULT_VIEWER_PORT, true, &file) {
            Ok((rec, msg)) => {
                self.recorder = Some(rec);
                msg
            }
            Err(e) => format!("Rerun recording failed: {e}"),
        };
        self.publish(|s| s.rerun = Some(msg));
    }

    fn log_targets(&self, step: usize, values: &[f32]) {
        if let Some(r) = &self.recorder {
            r.set_step(step as i64);
            drop(r.axis_scalars("targets", self.setup.axes(), values));
        }
    }

    /// The temperature and guidance into the Rerun stream, beside the targets.
    fn log_sampling(&self, step: usize, sampling: Sampling) {
        if let Some(r) = &self.recorder {
            r.set_step(step as i64);
            let names = ["temperature".to_owned(), "guidance".to_owned()];
            drop(r.axis_scalars("sampling", &names, &[sampling.temperature, sampling.guidance]));
        }
    }

    /// One control step: act, step the simulation, record, score, stream, publish.
    fn step(&mut self, task: &mut dyn Task, ep: &mut Run<'_>) {
        let chunks = ep.ctrl.chunks;
        let action = match ep.ctrl.act(&ep.obs) {
            Ok(a) => a,
            Err(e) => {
                ep.done = true;
                self.publish(|s| s.error = Some(format!("the policy failed at step {}: {e}", ep.step)));
                return;
            }
        };
        let planned = (ep.ctrl.chunks > chunks).then(|| (ep.step, ep.ctrl.target().to_vec()));
        let result = task.step(&action);
        if let Some(rec) = &mut ep.rec {
            rec.record(task, &action, &result);
        }
        ep.obs = result.obs;
        ep.all_obs.extend_from_slice(&ep.obs);
        ep.step += 1;
        ep.settled_for = if settled(task.outcome()) { ep.settled_for + 1 } else { 0 };
        ep.done = ep.step >= task.horizon() || ep.settled_for >= fpl_core::eval::settle_steps();
        let stride = self.setup.reward.as_ref().map_or(1, |r| r.model.config.stride.max(1));
        let rewards = (ep.step.is_multiple_of(stride) || ep.done).then(|| self.score(task, &ep.all_obs)).flatten();
        let poses = task.body_poses();
        self.stream(ep.step, &poses, &action, planned.is_some(), rewards.as_ref());
        let end = ep.done.then(|| EpisodeEnd {
            success: task.success(),
            outcome: task.outcome(),
            first_success_step: task.first_success_step(),
            steps: ep.step,
        });
        let episode =
            if ep.done { ep.rec.take().map(|rec| std::sync::Arc::new(self.finish(task, ep, rec))) } else { None };
        let now = Instant::now();
        self.rate.push_back(now);
        while self.rate.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1)) {
            self.rate.pop_front();
        }
        let rate = self.rate.len() as f64;
        let step = ep.step;
        self.publish(move |s| {
            s.step = step;
            s.poses = poses;
            s.action = Some(action);
            s.steps_per_sec = rate;
            if let Some(p) = planned {
                s.planned.push(p);
            }
            if let Some(r) = rewards {
                s.rewards = r;
            }
            if end.is_some() {
                s.end = end;
                s.episode = episode;
                s.running = false;
            }
        });
    }

    /// The reward model's g per axis over the observations so far: (step, g) per token.
    fn score(&self, task: &dyn Task, all_obs: &[f32]) -> Option<Vec<Vec<(usize, f32)>>> {
        let r = self.setup.reward.as_ref()?;
        let cfg = &r.model.config;
        let seqs = Sequences::from_observations(
            "live",
            all_obs,
            task.obs_dim(),
            cfg.stride,
            cfg.obs_mean.clone(),
            cfg.obs_std.clone(),
        );
        let len = all_obs.len() / task.obs_dim().max(1) - 1;
        let steps = seqs.token_steps(len);
        let table = HashMap::new();
        let mut out = Vec::with_capacity(r.stats.axes.len());
        for a in 0..r.stats.axes.len() {
            let curves = r.model.curves(&seqs, &["live"], &CondKey::Axis(a), &table).ok()?;
            let g = curves.into_iter().next().map(|(g, _)| g).unwrap_or_default();
            out.push(steps.iter().copied().zip(g).collect());
        }
        Some(out)
    }

    fn stream(
        &mut self,
        step: usize,
        poses: &[f32],
        action: &[f32],
        chunk: bool,
        rewards: Option<&Vec<Vec<(usize, f32)>>>,
    ) {
        let Some(rec) = &self.recorder else { return };
        rec.set_step(step as i64);
        let mut result = rec.log_poses(&self.setup.scene, poses).and_then(|()| rec.action(action));
        if let (Some(r), Some(model)) = (rewards, &self.setup.reward) {
            let last: Vec<f32> = r.iter().map(|c| c.last().map_or(f32::NAN, |p| p.1)).collect();
            result = result.and_then(|()| rec.axis_scalars("rewards", &model.stats.axes, &last));
        }
        if chunk {
            let images = self.images.get_or_insert_with(Images::new);
            if let Ok(images) = images {
                let frame = frame_instances(&self.setup.scene, |b| pose_of(poses, b));
                match images.render(&frame) {
                    Ok(img) => result = result.and_then(|()| rec.image_rgba(img.into_raw(), IMAGE_PX)),
                    Err(e) => result = result.and(Err(fpl_core::Error::Record(e))),
                }
            }
        }
        if let Err(e) = result {
            self.publish(|s| s.rerun = Some(format!("Rerun: {e}")));
        }
    }

    fn finish(&self, task: &dyn Task, ep: &Run<'_>, rec: EpisodeRecorder) -> Episode {
        let axes = self.setup.axes();
        let named = |v: &[f32]| -> BTreeMap<String, f32> { axes.iter().cloned().zip(v.iter().copied()).collect() };
        let id = format!("steer-{}-s{}-{}", self.setup.policy_id, ep.seed, now_unix_ms());
        let mut episode = rec.finish(task, id, Source::Rollout, ep.seed);
        episode.meta.policy_id = Some(self.setup.policy_id.clone());
        episode.meta.targets = Some(named(&ep.first_target));
        task.kind().name().clone_into(&mut episode.meta.mode);
        if !ep.changes.is_empty() {
            let log: Vec<serde_json::Value> =
                ep.changes.iter().map(|(s, v)| serde_json::json!({ "step": s, "targets": named(v) })).collect();
            episode.meta.expert = Some(serde_json::json!({ "target_changes": log }));
        }
        episode
    }
}

/// Body `b`'s pose from `n x 7` poses (identity when absent; body 0 is the world).
pub fn pose_of(poses: &[f32], b: usize) -> [f32; 7] {
    match poses.get(b * 7..b * 7 + 7) {
        Some(p) if b > 0 => [p[0], p[1], p[2], p[3], p[4], p[5], p[6]],
        _ => crate::render::frame::IDENTITY_POSE,
    }
}
