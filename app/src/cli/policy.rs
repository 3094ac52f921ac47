//! `fpl policy train` and `fpl eval`: train a reward-conditioned flow policy on a project, and
//! evaluate a policy in the simulator at a target, printing the paper's metrics.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::bail;
use fpl_core::axes::PolicyAxes;
use fpl_core::data::{Project, TaskKind};
use fpl_core::eval::{self, Metrics};
use fpl_core::methods::{Ask, Method};
use fpl_core::policy::{self, FlowPolicy, PolicyOptions, Target, folder};

/// Trains a policy with `method` and saves it; returns the report.
pub fn train(project_dir: &Path, method: Method, opts: &PolicyOptions) -> anyhow::Result<String> {
    if opts.train.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let project = Project::open(project_dir)?;
    let recipe = fpl_core::methods::recipe(&project, method)?;
    let (n_eps, axes) = (recipe.episodes.len(), recipe.axes.clone());
    let bar = super::progress_bar(opts.train.steps as u64, "policy");
    let progress = &mut |r: &policy::StepReport| {
        bar.set_position(r.step as u64);
        bar.set_message(format!("loss {:.4}", r.loss));
        true
    };
    let trained = policy::train_on(&project, &recipe, opts, progress)?;
    bar.finish_and_clear();
    let t = &trained.training;
    let mut out = format!(
        "trained policy {} ({method}) on {n_eps} episodes, {} samples, {} steps in {:.0} s\n",
        trained.id, t.n_samples, t.steps, t.seconds
    );
    if axes.is_empty() {
        out += "unconditioned\n";
    } else {
        let _ = writeln!(out, "conditioned on: {}", axes.join(", "));
    }
    if let Some((s, l)) = t.losses.last() {
        let _ = writeln!(out, "final loss {l:.4} (step {s})");
    }
    let on_off = |b: bool| if b { "on" } else { "off" };
    let cfg = &trained.policy.config;
    let _ = writeln!(
        out,
        "settings: {} (grip timer {}, clamped inputs {}, batch {}, lr {})",
        t.settings.as_deref().unwrap_or("given by the caller"),
        on_off(cfg.net.grip_timer),
        on_off(!cfg.norm.obs_range.is_empty()),
        t.batch,
        t.lr
    );
    if let Some(s) = &t.stopped {
        let _ = writeln!(out, "warning: {s}");
    }
    let _ = writeln!(out, "saved to {}", trained.dir.display());
    Ok(out)
}

/// The target of `fpl eval`: parsed from `--target`, the automatic one (the experiment's target
/// for evaluation task `kind`, from the project's scores), or all zeros.
pub fn resolve_target(
    project: &Project,
    policy: &FlowPolicy,
    text: Option<&str>,
    auto: bool,
    kind: TaskKind,
) -> anyhow::Result<Target> {
    let axes = &policy.config.axes;
    if auto {
        if axes.is_empty() {
            bail!("--auto-target: policy is unconditioned; it has no axes to target");
        }
        let name = policy.config.reward_model.as_deref();
        let reward = fpl_core::reward::load(project, name)?;
        let (metas, scores): (Vec<_>, Vec<Vec<f32>>) =
            project.episodes().iter().filter_map(|m| Some((m, reward.standardized(&m.id)?))).unzip();
        let ask = if kind == TaskKind::BimodalSquareInverted { Ask::Inverted } else { Ask::Best };
        return Ok(eval::task_target(project.task(), &metas, &scores, &scores, axes.len(), ask)?);
    }
    let Some(text) = text else { return Ok(Target::zero(axes.len())) };
    if axes.is_empty() {
        bail!("--target: policy is unconditioned; it takes no target");
    }
    let groups = PolicyAxes::load(project.root())?;
    let resolve = |s: &str| {
        let g = groups.as_ref()?;
        let i = g.axis_of(s)?;
        let name = g.names().get(i).copied()?;
        axes.iter().position(|a| a == name)
    };
    Ok(Target::parse(text, axes, &resolve)?)
}

/// The project of an evaluation of `episodes` rollouts on `kind` (`fpl eval`, `fpl eval-grid`):
/// at least one rollout, and a task whose data the project holds.
pub fn open_to_evaluate(project_dir: &Path, kind: TaskKind, episodes: usize) -> anyhow::Result<Project> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let project = Project::open(project_dir)?;
    if !project.task().has_simulator() {
        bail!("{}: {}", project_dir.display(), fpl_core::sim::no_simulator());
    }
    if kind.data_task() != project.task() {
        bail!("{}: this project holds {} episodes; cannot evaluate on {kind}", project_dir.display(), project.task());
    }
    Ok(project)
}

/// How `fpl eval` runs, besides where and how often.
#[derive(Default)]
pub struct EvalArgs<'a> {
    /// Per-axis target text ("speed=1.5,right peg=1"); None: every axis at 0 (or the automatic
    /// target).
    pub target: Option<&'a str>,
    pub auto_target: bool,
    /// Add the rollouts to the project.
    pub record: bool,
    /// Sample otherwise than the policy's own settings.
    pub sampling: Sampling,
}

/// The policy an evaluation runs, and on which task (`--project`, `--policy`, `--task`).
#[derive(Clone, Debug, clap::Args)]
pub struct PolicyAt {
    #[arg(long)]
    pub project: std::path::PathBuf,
    /// The policy id (a folder under policies/).
    #[arg(long)]
    pub policy: String,
    #[arg(long, value_enum)]
    pub task: super::args::TaskArg,
}

/// Sampling settings that replace a saved policy's own (`--temperature`, `--guidance`).
#[derive(Clone, Copy, Debug, Default, clap::Args)]
pub struct Sampling {
    /// Sample at this temperature instead of the one saved with the policy.
    #[arg(long)]
    pub temperature: Option<f32>,
    /// Sample with this guidance weight instead of the one saved with the policy.
    #[arg(long)]
    pub guidance: Option<f32>,
}

/// Loads policy `id`, sampling with `sampling`'s settings where they are given.
pub fn load_at(root: &Path, id: &str, sampling: Sampling) -> anyhow::Result<FlowPolicy> {
    let mut policy = folder::load(root, id)?;
    if let Some(t) = sampling.temperature {
        fpl_core::policy::check_temperature(t).map_err(|e| anyhow::anyhow!("--{e}"))?;
        policy.config.temperature = t;
    }
    if let Some(w) = sampling.guidance {
        fpl_core::policy::check_guidance(w).map_err(|e| anyhow::anyhow!("--{e}"))?;
        policy.config.guidance = w;
    }
    Ok(policy)
}

/// Runs `episodes` evaluation rollouts; optionally records them into the project.
pub fn eval(
    project_dir: &Path,
    policy_id: &str,
    kind: TaskKind,
    episodes: usize,
    args: &EvalArgs<'_>,
) -> anyhow::Result<String> {
    let mut project = open_to_evaluate(project_dir, kind, episodes)?;
    let policy = load_at(project.root(), policy_id, args.sampling)?;
    let target = resolve_target(&project, &policy, args.target, args.auto_target, kind)?;
    let prior = project.episodes().iter().filter(|m| m.policy_id.as_deref() == Some(policy_id)).count();
    let prefix = format!("{policy_id}-{}-r{prior:04}", kind.name());
    let bar = super::progress_bar(episodes as u64, "eval");
    let started = std::time::Instant::now();
    let spec = eval::EvalSpec { kind, episodes, target: &target, seed_base: 0, prefix: &prefix };
    let eps = eval::evaluate(&policy, policy_id, &spec, &mut |_, _| bar.inc(1))?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    let metas: Vec<_> = eps.iter().map(|e| e.meta.clone()).collect();
    let m = eval::metrics(&metas);
    let mut out = format!(
        "policy {policy_id} on {kind}, {episodes} episodes, target [{}], temperature {}, guidance {}\n",
        target.describe(&policy.config.axes),
        policy.config.temperature,
        policy.config.guidance
    );
    out += &metrics_table(kind, &m);
    let (sampled, saturated) = policy.chunk_counts();
    let _ = writeln!(
        out,
        "  chunks at the sampling bound (the network off its data): {saturated} of {sampled} ({:.1}%)",
        100.0 * saturated as f64 / sampled.max(1) as f64
    );
    let _ = writeln!(out, "{:.1} s ({:.2} episodes/s)", secs, episodes as f64 / secs.max(1e-9));
    if args.record {
        project.add_episodes(&eps)?;
        let _ = writeln!(out, "recorded {} rollouts into {} ({prefix}-*)", eps.len(), project_dir.display());
    }
    Ok(out)
}

/// The metrics as a small table.
pub fn metrics_table(kind: TaskKind, m: &Metrics) -> String {
    let mut out = String::new();
    let t1s = m.t1s.map_or("-".to_owned(), |t| format!("{t:.1}"));
    let _ = writeln!(out, "  success      {:.3}", m.success);
    let _ = writeln!(out, "  T1S          {t1s}");
    let _ = writeln!(out, "  throughput   {:.3}", m.throughput);
    if kind == TaskKind::ObjectRearrangement {
        let _ = writeln!(out, "  partial      {:.3}", m.partial);
        let _ = writeln!(out, "  full         {:.3}", m.full);
        let _ = writeln!(out, "  strict       {:.3}", m.strict);
    } else {
        let f = |t: Option<f64>| t.map_or("-".to_owned(), |t| format!("{t:.1}"));
        let _ = writeln!(out, "  nut on left  {} (mean step {})", m.peg_left, f(m.t_on_left));
        let _ = writeln!(out, "  nut on right {} (mean step {})", m.peg_right, f(m.t_on_right));
        let _ = writeln!(out, "  on no peg    {}", m.peg_none);
    }
    out
}
