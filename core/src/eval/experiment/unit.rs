//! One (task, seed, method) unit of an experiment: its project, its policy, its evaluations.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::ExperimentConfig;
use super::lock;
use super::prepare::{self, LabelSpec, StageStamp};
use crate::axes::TextEncoder;
use crate::data::{Episode, Outcome, Project, Source, TaskKind};
use crate::eval::{EvalSpec, Metrics, evaluate, metrics, recipe_target};
use crate::methods::{self, Ask, Labels, Method};
use crate::policy::{self, FlowPolicy, PolicyOptions, Target};
use crate::reward::RewardOptions;
use crate::{Error, Result};

/// Evaluation seeds of experiment seed s are `eval_seed(EVAL_SEED_BASE + s, i)`; the BC rollouts
/// Filtered BC draws on use `ROLLOUT_SEED_BASE + s`. Demos use seed s itself.
pub const EVAL_SEED_BASE: u64 = 100_000;
pub const ROLLOUT_SEED_BASE: u64 = 50_000;
/// Policy steps between training snapshots (about 7 s of training; a snapshot is 8 MB).
pub const SNAPSHOT_EVERY: usize = 1000;

/// What one evaluation episode ended as (for the plots).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Final (x, y) of the first object (the nut; the bread).
    pub final_xy: [f32; 2],
    /// Bimodal Square: the peg the nut ended on ("left", "right", "none").
    pub peg: Option<String>,
    /// First step the nut sat on a peg.
    pub on_peg_step: Option<usize>,
    pub first_success_step: Option<usize>,
}

/// One evaluation of a unit's policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// "normal" or "inverted".
    pub name: String,
    pub task: TaskKind,
    pub axes: Vec<String>,
    pub target: Vec<f32>,
    pub metrics: Metrics,
    /// Per oracle axis: its mean ground-truth value over the rollouts.
    pub axis_means: Vec<(String, f64)>,
    pub episodes: Vec<EpisodeSummary>,
}

/// A finished unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitResult {
    pub task: TaskKind,
    /// The data seed (the experiment's seed i is `split.seed(i)`).
    pub seed: usize,
    /// The split the seed belongs to (results saved before the field: dev).
    #[serde(default)]
    pub split: crate::data::Split,
    pub method: Method,
    pub label: String,
    pub policy_id: String,
    pub train_episodes: usize,
    pub evals: Vec<EvalResult>,
    /// Seconds per phase: demos, labels, reward, rollouts (shared stages, counted where they
    /// were built), policy, eval.
    pub phases: Vec<(String, f64)>,
}

impl UnitResult {
    /// One line for the log.
    pub fn summary(&self) -> String {
        self.evals
            .iter()
            .map(|e| {
                format!(
                    "{}: success {:.2}, throughput {:.2}, T1S {}",
                    e.name,
                    e.metrics.success,
                    e.metrics.throughput,
                    e.metrics.t1s.map_or("-".into(), |t| format!("{t:.0}"))
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// The evaluation named `name`.
    pub fn eval(&self, name: &str) -> Option<&EvalResult> {
        self.evals.iter().find(|e| e.name == name)
    }
}

/// Where a unit's result goes.
pub fn unit_path(out: &Path, task: TaskKind, seed: usize, method: Method) -> PathBuf {
    out.join("runs").join(task.name()).join(format!("seed-{seed}")).join(format!("{}.json", method.name()))
}

/// A finished unit's result (None when missing or unreadable: the unit is redone).
pub fn load(path: &Path) -> Option<UnitResult> {
    crate::data::read_json(path, "experiment result").ok()
}

/// Runs one unit from whatever shared stages exist.
pub fn run_unit(
    out: &Path,
    config: &ExperimentConfig,
    task: TaskKind,
    seed: usize,
    method: Method,
    log: &mut dyn FnMut(&str),
) -> Result<UnitResult> {
    let _span = tracing::info_span!("experiment_unit", task = task.name(), seed, method = method.name()).entered();
    let sd = prepare::seed_dir(out, task, seed);
    let mut phases: Vec<(String, f64)> = Vec::new();
    let (demos, s) = demos_project(&sd.join("demos"), task, config.demos_of(task), seed as u64, config.mix, log)?;
    add_fresh(out, &sd.join("demos"), &mut phases, s.as_ref())?;
    let episodes = crate::methods::load_all(&demos)?;
    let reward = crate::methods::task_settings(task)?.reward_options(RewardOptions {
        epochs: config.reward_epochs,
        stride: 8,
        ..RewardOptions::default()
    });
    let spec = LabelSpec { pairs: config.pairs_of(task), seed: seed as u64, reward: &reward };
    let encoder = || TextEncoder::load_default();
    let mut opts = policy_options(config, task, seed, method)?;
    // A unit killed while its policy trains continues from the last snapshot when run again.
    opts.snapshot = Some(policy::Snapshot {
        path: unit_path(out, task, seed, method).with_extension("policy-snapshot"),
        every: SNAPSHOT_EVERY,
    });
    let project = match method {
        Method::Bc | Method::AdvantageConditioning => demos,
        Method::FilteredBc => {
            let (p, s) = filtered_project(out, &sd, &demos, &episodes, config, seed, log)?;
            add_fresh(out, &sd.join("filtered"), &mut phases, s.as_ref())?;
            p
        }
        m => {
            let dir = match m.labels() {
                Labels::Single { match_comparisons: false } => sd.join("single"),
                Labels::Single { match_comparisons: true } => sd.join("single-k"),
                _ => sd.join("multi"),
            };
            log(&format!("  labels and reward model in {}", dir.display()));
            let _held = stage_lock(&dir, log)?;
            let (p, s) = prepare::labelled_project(&dir, task, &episodes, m.labels(), &spec, &encoder)?;
            add_fresh(out, &dir, &mut phases, s.as_ref())?;
            p
        }
    };
    let t = Instant::now();
    let recipe = methods::recipe(&project, method)?;
    let train_episodes = recipe.episodes.len();
    // The targets come from the training conditioning, which is dropped before the evaluation.
    let target = recipe_target(&recipe, task, Ask::Best)?;
    let inverted =
        (task == TaskKind::BimodalSquare).then(|| recipe_target(&recipe, task, Ask::Inverted)).transpose()?;
    let policy = if method == Method::Bc {
        bc_policy(out, &project, &opts, log)?
    } else if let Some(p) = saved_policy(&project, &opts) {
        log("  the policy an earlier run of this unit saved before it stopped");
        p
    } else {
        let resumed = opts.snapshot.as_ref().is_some_and(|s| s.path.exists());
        let from = if resumed { " (continuing from the snapshot of a stopped run)" } else { "" };
        log(&format!("  training the {} policy on {train_episodes} episodes{from}", method.name()));
        policy::train_on(&project, &recipe, &opts, &mut |_| true)?.policy
    };
    drop(recipe);
    phases.push(("policy".into(), t.elapsed().as_secs_f64()));
    let t = Instant::now();
    let id = opts.id.clone().unwrap_or_default();
    let mut evals = vec![eval_one(&policy, &id, "normal", task, &target, config, seed)?];
    if let Some(inverted) = &inverted {
        evals.push(eval_one(&policy, &id, "inverted", TaskKind::BimodalSquareInverted, inverted, config, seed)?);
    }
    phases.push(("eval".into(), t.elapsed().as_secs_f64()));
    Ok(UnitResult {
        task,
        seed,
        split: config.split,
        method,
        label: method.label().into(),
        policy_id: id,
        train_episodes,
        evals,
        phases,
    })
}

/// Counts a stage built now in the unit's phases and in the folder's `stages.jsonl` (one line
/// per stage built: which process built it and how long it took).
fn add_fresh(out: &Path, dir: &Path, phases: &mut Vec<(String, f64)>, s: Option<&StageStamp>) -> Result<()> {
    if let Some(s) = s {
        phases.extend(s.phases.iter().cloned());
        record_stage(out, dir, s.seconds)?;
    }
    Ok(())
}

/// Appends a built stage's line to `out/stages.jsonl`.
fn record_stage(out: &Path, dir: &Path, seconds: f64) -> Result<()> {
    let line = serde_json::json!({
        "stage": dir.strip_prefix(out).unwrap_or(dir).to_string_lossy().replace('\\', "/"),
        "host": lock::host(),
        "pid": std::process::id(),
        "seconds": seconds,
        "finished_unix_ms": crate::data::now_unix_ms(),
    });
    lock::append_line(&out.join("stages.jsonl"), &line.to_string())
}

/// Holds the lock of the stage folder `dir` (waiting, and saying so, while another process or
/// thread builds it).
fn stage_lock(dir: &Path, log: &mut dyn FnMut(&str)) -> Result<lock::Held> {
    lock::acquire(&lock::lock_path_of(dir), &mut |h| log(&format!("  waiting for {} (built by {h})", dir.display())))
}

/// The task's settings file (`methods::task_settings`), with the experiment's overrides.
fn policy_options(config: &ExperimentConfig, task: TaskKind, seed: usize, method: Method) -> Result<PolicyOptions> {
    let settings = crate::methods::task_settings(task)?;
    let policy = config.policy_of(&settings, method);
    let mut opts = crate::methods::TaskSettings { policy, ..settings }.policy_options();
    opts.id = Some(method.name().into());
    if let Some(steps) = config.policy_steps {
        opts.train.steps = steps;
    }
    opts.train.seed = seed as u64;
    Ok(opts)
}

/// The demos of a seed (None as the stamp: built earlier, its time counted then).
fn demos_project(
    dir: &Path,
    task: TaskKind,
    n: usize,
    seed: u64,
    mix: crate::sim::expert::DemoMix,
    log: &mut dyn FnMut(&str),
) -> Result<(Project, Option<StageStamp>)> {
    let _held = stage_lock(dir, log)?;
    prepare::clear_unfinished(dir)?;
    if prepare::finished(dir).is_some() {
        return Ok((Project::open(dir)?, None));
    }
    let t = Instant::now();
    let mut p = Project::create(dir, task)?;
    p.set_demo_seed(Some(seed))?;
    p.add_episodes(&crate::sim::generate_demos_mix(task, n, seed, mix, &|_| {})?)?;
    let s =
        StageStamp { seconds: t.elapsed().as_secs_f64(), phases: vec![("demos".into(), t.elapsed().as_secs_f64())] };
    prepare::stamp(dir, &s)?;
    Ok((p, Some(s)))
}

/// The policy `opts.id` when it was saved with `opts`'s settings (`training.json`, written last):
/// the BC stage's, or a unit's whose earlier run stopped during its evaluation.
fn saved_policy(project: &Project, opts: &PolicyOptions) -> Option<FlowPolicy> {
    let id = opts.id.as_deref()?;
    let path = policy::policy_dir(project.root(), id).join("training.json");
    let t: policy::PolicyTraining = crate::data::read_json(&path, "policy training record").ok()?;
    let s = &opts.train;
    let same = t.steps == s.steps
        && t.seed == s.seed
        && t.batch == s.batch
        && t.lr.to_bits() == s.lr.to_bits()
        && t.cond_noise.to_bits() == s.cond_noise.to_bits();
    if same { policy::folder::load(project.root(), id).ok() } else { None }
}

/// The BC policy of the demos project: trained once, reused by BC and by Filtered BC's rollouts.
/// Its training is a stage of its own (`demos/policies/bc`, locked like the others).
fn bc_policy(out: &Path, demos: &Project, opts: &PolicyOptions, log: &mut dyn FnMut(&str)) -> Result<FlowPolicy> {
    let id = Method::Bc.name();
    let dir = policy::policy_dir(demos.root(), id);
    let _held = stage_lock(&dir, log)?;
    let snapshot = Some(policy::Snapshot { path: dir.with_extension("snapshot"), every: SNAPSHOT_EVERY });
    let opts = PolicyOptions { id: Some(id.into()), snapshot, ..opts.clone() };
    if let Some(p) = saved_policy(demos, &opts) {
        return Ok(p);
    }
    log("  training the bc policy on the demos");
    let t = Instant::now();
    let recipe = methods::recipe(demos, Method::Bc)?;
    let policy = policy::train_on(demos, &recipe, &opts, &mut |_| true)?.policy;
    record_stage(out, &dir, t.elapsed().as_secs_f64())?;
    Ok(policy)
}

/// Demos plus `config.rollouts` rollouts of the BC policy (Filtered BC keeps the successful).
fn filtered_project(
    out: &Path,
    sd: &Path,
    demos: &Project,
    episodes: &[Episode],
    config: &ExperimentConfig,
    seed: usize,
    log: &mut dyn FnMut(&str),
) -> Result<(Project, Option<StageStamp>)> {
    let dir = sd.join("filtered");
    let _held = stage_lock(&dir, log)?;
    prepare::clear_unfinished(&dir)?;
    if prepare::finished(&dir).is_some() {
        return Ok((Project::open(&dir)?, None));
    }
    let mut opts = policy_options(config, demos.task(), seed, Method::Bc)?;
    opts.id = Some(Method::Bc.name().into());
    let t = Instant::now();
    let bc = bc_policy(out, demos, &opts, log)?;
    let trained = t.elapsed().as_secs_f64();
    log(&format!("  {} rollouts of the bc policy", config.rollouts));
    let t = Instant::now();
    let kind = demos.task();
    let spec = EvalSpec {
        kind,
        episodes: config.rollouts,
        target: &Target::zero(0),
        seed_base: ROLLOUT_SEED_BASE + seed as u64,
        prefix: "bc-rollout",
    };
    let mut rollouts = evaluate(&bc, Method::Bc.name(), &spec, &mut |_, _| {})?;
    for r in &mut rollouts {
        r.meta.source = Source::Rollout;
        r.meta.iteration = Some(1);
    }
    let mut p = Project::create(&dir, kind)?;
    p.set_demo_seed(Some(seed as u64))?;
    p.add_episodes(episodes)?;
    p.add_episodes(&rollouts)?;
    let s = StageStamp {
        seconds: trained + t.elapsed().as_secs_f64(),
        phases: vec![("policy".into(), trained), ("rollouts".into(), t.elapsed().as_secs_f64())],
    };
    prepare::stamp(&dir, &s)?;
    Ok((p, Some(s)))
}

/// Evaluates `policy` at `target` on the unit's evaluation seeds.
pub(super) fn eval_one(
    policy: &FlowPolicy,
    id: &str,
    name: &str,
    kind: TaskKind,
    target: &Target,
    config: &ExperimentConfig,
    seed: usize,
) -> Result<EvalResult> {
    let spec = EvalSpec {
        kind,
        episodes: config.eval_episodes,
        target,
        seed_base: EVAL_SEED_BASE + seed as u64,
        prefix: name,
    };
    let eps = evaluate(policy, id, &spec, &mut |_, _| {})?;
    let metas: Vec<_> = eps.iter().map(|e| e.meta.clone()).collect();
    let axes = crate::oracle::task_axes(kind);
    let values: Vec<Vec<f64>> = metas.iter().map(crate::oracle::axis_values).collect();
    let n = values.len().max(1) as f64;
    let axis_means = axes
        .iter()
        .enumerate()
        .map(|(i, a)| (a.name.to_owned(), values.iter().map(|v| v[i]).sum::<f64>() / n))
        .collect();
    let episodes = eps.iter().map(summarise).collect::<Result<Vec<_>>>()?;
    Ok(EvalResult {
        name: name.into(),
        task: kind,
        axes: policy.config.axes.clone(),
        target: target.values.clone(),
        metrics: metrics(&metas),
        axis_means,
        episodes,
    })
}

fn summarise(e: &Episode) -> Result<EpisodeSummary> {
    let last = e.obs(e.meta.len);
    if last.len() < 2 {
        return Err(Error::episode(e.meta.id.clone(), "observation too short"));
    }
    let (peg, on_peg_step) = match e.meta.outcome {
        Outcome::Square { peg } => {
            let on = e.meta.events.iter().find(|ev| ev.kind == crate::data::EventKind::OnPeg).map(|ev| ev.step);
            (Some(peg.name().to_owned()), on)
        }
        Outcome::Rearrangement(_) | Outcome::Unknown => (None, None),
    };
    Ok(EpisodeSummary { final_xy: [last[0], last[1]], peg, on_peg_step, first_success_step: e.meta.first_success_step })
}
