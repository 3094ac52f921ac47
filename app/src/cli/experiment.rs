//! `fpl experiment`: runs (or resumes) the paper's simulation comparison and writes its tables
//! and plots into the output folder; `plan`, `run-unit` and `merge` do the same in pieces, for
//! several processes or the nodes of a cluster sharing the folder (deploy/slurm, deploy/k8s).

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::args::ExperimentTask;
use fpl_core::eval::experiment::{self, ExperimentConfig, plan};

/// `fpl experiment`'s flags: either the whole run (`--out` and the settings) or a subcommand.
#[derive(Clone, Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: Option<ExperimentCommand>,
    #[command(flatten)]
    pub settings: Settings,
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Jobs run in parallel, each on one thread (policy training uses one core well): each takes a
    /// (task, seed) group, and one with no group left takes units of the running groups.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
}

/// The pieces of a run on several processes or machines.
#[derive(Clone, Debug, clap::Subcommand)]
pub enum ExperimentCommand {
    /// Write the run's settings and its unit list (DIR/plan.json) without computing anything.
    Plan {
        #[command(flatten)]
        settings: Settings,
        #[arg(long)]
        out: PathBuf,
    },
    /// Compute units of a planned folder (others may work on it at the same time: stages and
    /// units are locked, none is computed twice). Settings given here must be the planned ones.
    RunUnit {
        #[arg(long)]
        out: PathBuf,
        /// Unit ids from plan.json (comma-separated), e.g. bimodal-square/seed-0/fpl.
        #[arg(long, required_unless_present = "shard", conflicts_with = "shard")]
        unit: Option<String>,
        /// K/N: the units whose index in the plan is K modulo N. K may be `env`: from
        /// SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX (a Kubernetes Indexed Job).
        #[arg(long)]
        shard: Option<String>,
        #[command(flatten)]
        settings: Settings,
    },
    /// Which planned units are done (where, how long), being computed (by whom) or still to do,
    /// and which stages are being built.
    Status {
        #[arg(long)]
        out: PathBuf,
    },
    /// Write results.csv/json, table.md, the plots and a wall_time.jsonl line from every finished
    /// unit; fails (after writing them) when planned units are missing, naming them.
    Merge {
        #[arg(long)]
        out: PathBuf,
    },
    /// Tune every method alike on the dev seeds: each method over the same grid of policy knobs
    /// (GRID: a TOML file with lists `grip_timer`, `clamp_inputs`, `temperature`, `guidance`) at
    /// the same budget (the settings below); writes grid.md (the whole table), and per task
    /// chosen-<task>.toml, the `[method.<name>]` tables with each method's best dev mean.
    Tune {
        #[command(flatten)]
        settings: Settings,
        #[arg(long)]
        grid: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Jobs run in parallel, as for `fpl experiment`.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
    },
}

/// The experiment's settings. Each has a default for `fpl experiment` and `plan`; given to
/// `run-unit`, each is checked against the plan instead.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct Settings {
    /// The task (default: all).
    #[arg(long, value_enum)]
    pub task: Option<ExperimentTask>,
    /// Seeds per task (default: 3).
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Comma-separated method names (default: all seven).
    #[arg(long, value_delimiter = ',', value_parser = crate::cli::args::method_parser(&fpl_core::methods::Method::TABLE))]
    pub methods: Option<Vec<fpl_core::methods::Method>>,
    /// Demos per seed (default: the paper's 200 / 300).
    #[arg(long)]
    pub demos: Option<usize>,
    /// FPL's preference pairs (default: the paper's 100 / 70).
    #[arg(long)]
    pub pairs: Option<usize>,
    /// Rollouts of the BC policy that Filtered BC draws its successes from (default: 100).
    #[arg(long)]
    pub rollouts: Option<usize>,
    /// Evaluation episodes per policy and target (default: 50).
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Policy training steps (default: each task's settings, core/src/methods/task_settings/).
    #[arg(long)]
    pub policy_steps: Option<usize>,
    /// Reward model epochs (default: 50).
    #[arg(long)]
    pub reward_epochs: Option<usize>,
    /// Object Rearrangement's demo mix, as for `fpl demos --mix` (default: handling).
    #[arg(long, value_enum)]
    pub mix: Option<super::args::MixArg>,
    /// Which data seeds: dev (0, 1, ...; the default, for choosing settings) or test (1000, 1001,
    /// ...; for the reported table only).
    #[arg(long, value_enum)]
    pub split: Option<super::args::SplitArg>,
}

impl Settings {
    /// `base` with every given setting applied.
    pub fn apply(&self, mut c: ExperimentConfig) -> anyhow::Result<ExperimentConfig> {
        if let Some(t) = self.task {
            c.tasks = t.kinds();
        }
        if let Some(s) = self.seeds {
            c.seeds = s;
        }
        if let Some(m) = &self.methods {
            c.methods.clone_from(m);
        }
        if self.demos.is_some() {
            c.demos = self.demos;
        }
        if self.pairs.is_some() {
            c.pairs = self.pairs;
        }
        if let Some(r) = self.rollouts {
            c.rollouts = r;
        }
        if let Some(e) = self.eval_episodes {
            c.eval_episodes = e;
        }
        if self.policy_steps.is_some() {
            c.policy_steps = self.policy_steps;
        }
        if let Some(e) = self.reward_epochs {
            c.reward_epochs = e;
        }
        if let Some(m) = self.mix {
            c.mix = m.mix();
        }
        if let Some(s) = self.split {
            c.split = s.split();
        }
        Ok(c)
    }

    /// The experiment's settings: the defaults with the given ones applied, validated.
    pub fn config(&self) -> anyhow::Result<ExperimentConfig> {
        let c = self.apply(ExperimentConfig::paper(ExperimentTask::All.kinds(), 3))?;
        c.validate()?;
        Ok(c)
    }

    /// Refuses a folder planned with settings other than the given ones.
    fn check(&self, out: &Path, planned: &ExperimentConfig) -> anyhow::Result<()> {
        let asked = self.apply(planned.clone())?;
        if asked != *planned {
            anyhow::bail!(
                "{} was planned with other settings: {}; give this shard the planned settings or point it at another --out",
                out.display(),
                experiment::settings_diff(planned, &asked).join(", ")
            );
        }
        Ok(())
    }
}

/// The experiment's settings from the arguments.
pub fn config(args: &ExperimentArgs) -> anyhow::Result<ExperimentConfig> {
    args.settings.config()
}

/// Runs `fpl experiment` or one of its subcommands; returns the report to print.
pub fn run(args: &ExperimentArgs) -> anyhow::Result<String> {
    let started = Instant::now();
    let log = |line: &str| eprintln!("[{:>7.1}s] {line}", started.elapsed().as_secs_f64());
    match &args.command {
        None => {
            let out = args.out.as_deref().ok_or_else(|| anyhow::anyhow!("--out is required"))?;
            let results = experiment::run(out, &config(args)?, args.jobs, &log)?;
            report(out, &results, started)
        }
        Some(ExperimentCommand::Plan { settings, out }) => {
            let p = plan::write(out, &settings.config()?)?;
            Ok(format!(
                "planned {} units in {}; compute them with `fpl experiment run-unit --out {} --shard K/N` \
                 (any number of processes or nodes), then `fpl experiment merge --out {}`\n",
                p.units.len(),
                plan::plan_path(out).display(),
                out.display(),
                out.display()
            ))
        }
        Some(ExperimentCommand::RunUnit { out, unit, shard, settings }) => {
            let saved = plan::read(out)?;
            settings.check(out, &saved.config)?;
            plan::check_units(out, &saved, &plan::plan(&saved.config)?)?;
            let units = match (unit, shard) {
                (Some(ids), _) => ids
                    .split(',')
                    .map(|id| {
                        let id = id.trim();
                        saved.units.iter().find(|u| u.id == id).ok_or_else(|| {
                            anyhow::anyhow!(
                                "{}: no unit {id} in the plan (ids look like {})",
                                plan::plan_path(out).display(),
                                saved.units.first().map_or("", |u| u.id.as_str())
                            )
                        })
                    })
                    .collect::<anyhow::Result<Vec<_>>>()?,
                (None, Some(s)) => {
                    let (k, n) = parse_shard(s)?;
                    plan::shard(&saved, k, n)?
                }
                (None, None) => anyhow::bail!("give --unit ID or --shard K/N"),
            };
            let n = experiment::run_units(out, &saved.config, &units, true, &log)?;
            Ok(format!(
                "{n} of {} units computed here in {:.1} s (the others were done or computed elsewhere)\n",
                units.len(),
                started.elapsed().as_secs_f64()
            ))
        }
        Some(ExperimentCommand::Status { out }) => status(out),
        Some(ExperimentCommand::Tune { settings, grid, out, jobs }) => {
            if settings.split == Some(super::args::SplitArg::Test) {
                anyhow::bail!(
                    "fpl experiment tune: --split test refused; settings are chosen on dev seeds only, \
                     test seeds are for the reported table (`fpl experiment --split test`)"
                );
            }
            let grid_file = experiment::tune::Grid::read(grid)?;
            let tuned = experiment::tune::run(out, &settings.config()?, &grid_file, *jobs, &log)?;
            let mut text = experiment::tune::grid_markdown(&tuned);
            for task in tuned.tasks() {
                text += &format!("\n{}", experiment::tune::chosen_toml(&tuned, task));
            }
            Ok(format!(
                "{text}\ntuned in {:.1} min; written to {}/grid.md and chosen-<task>.toml\n",
                started.elapsed().as_secs_f64() / 60.0,
                out.display()
            ))
        }
        Some(ExperimentCommand::Merge { out }) => {
            let merged = experiment::merge(out)?;
            let text = report(out, &merged.results, started)?;
            if !merged.missing.is_empty() {
                anyhow::bail!(
                    "{text}{} of the planned units have no result yet: {}",
                    merged.missing.len(),
                    merged.missing.join(", ")
                );
            }
            Ok(text)
        }
    }
}

/// `fpl experiment status`: a line per unit, the stages being built, then the counts.
fn status(out: &Path) -> anyhow::Result<String> {
    use experiment::UnitState;
    let experiment::Status { units, building } = experiment::status(out)?;
    let mut text = String::new();
    let (mut done, mut running) = (0, 0);
    for (u, state) in &units {
        let what = match state {
            UnitState::Done(line) => {
                done += 1;
                match line {
                    Some(l) => format!(
                        "done     {:>6.0} s on {} (pid {})",
                        l["wall_seconds"].as_f64().unwrap_or(0.0),
                        l["host"].as_str().unwrap_or("?"),
                        l["pid"]
                    ),
                    None => "done".to_owned(),
                }
            }
            UnitState::Running(holder) => {
                running += 1;
                format!("running  on {holder}")
            }
            UnitState::Todo => "to do".to_owned(),
        };
        text += &format!("{:<48} {what}\n", u.id);
    }
    for (stage, holder) in &building {
        text += &format!("building {stage} on {holder}\n");
    }
    text += &format!("{} units: {done} done, {running} running, {} to do\n", units.len(), units.len() - done - running);
    Ok(text)
}

/// The plots, and the text to print: the table and where the files are.
fn report(out: &Path, results: &[experiment::UnitResult], started: Instant) -> anyhow::Result<String> {
    // Under the reports' lock: processes finishing together take turns writing the PNGs.
    let held = experiment::lock::acquire(&out.join("reports.lock"), &mut |_| {})?;
    let plots = super::plots::write_all(out, results)?;
    drop(held);
    let mut report = experiment::table_markdown(results);
    report += &format!(
        "\nwrote {}/results.csv, results.json, table.md and {} plots ({}) in {:.1} s\n",
        out.display(),
        plots.len(),
        plots.join(", "),
        started.elapsed().as_secs_f64()
    );
    Ok(report)
}

/// `--shard K/N`, K a number or `env`.
pub fn parse_shard(s: &str) -> anyhow::Result<(usize, usize)> {
    let (k, n) = s.split_once('/').ok_or_else(|| anyhow::anyhow!("--shard {s}: expected K/N, e.g. 0/4 or env/4"))?;
    let n: usize = n.trim().parse().map_err(|_| anyhow::anyhow!("--shard {s}: N must be a number"))?;
    let k = if k.trim() == "env" {
        let (name, value) = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|x| (*v, x)))
            .ok_or_else(|| {
                anyhow::anyhow!("--shard {s}: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set")
            })?;
        value.trim().parse().map_err(|_| anyhow::anyhow!("--shard {s}: {name}={value:?} is not a number"))?
    } else {
        k.trim().parse().map_err(|_| anyhow::anyhow!("--shard {s}: K must be a number or `env`"))?
    };
    // The range of K is checked by `plan::shard`.
    Ok((k, n))
}
