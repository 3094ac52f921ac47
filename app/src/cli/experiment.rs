//! `fpl experiment`: runs (or resumes) the paper's simulation comparison and writes its tables
//! and plots into the output folder.

use std::path::PathBuf;
use std::time::Instant;

use super::args::ExperimentTask;
use fpl_core::eval::experiment::{self, ExperimentConfig};

/// What the command line asked for (`fpl experiment`'s flags).
#[derive(Clone, Debug, clap::Args)]
pub struct ExperimentArgs {
    #[arg(long, value_enum, default_value_t = ExperimentTask::All)]
    pub task: ExperimentTask,
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    #[arg(long)]
    pub out: PathBuf,
    /// Comma-separated method names (default: all seven).
    #[arg(long)]
    pub methods: Option<String>,
    /// Demos per seed (default: the paper's 200 / 300).
    #[arg(long)]
    pub demos: Option<usize>,
    /// FPL's preference pairs (default: the paper's 100 / 70).
    #[arg(long)]
    pub pairs: Option<usize>,
    /// Rollouts of the BC policy that Filtered BC draws its successes from.
    #[arg(long, default_value_t = 100)]
    pub rollouts: usize,
    #[arg(long, default_value_t = 50)]
    pub eval_episodes: usize,
    /// Policy training steps (default: each task's settings, core/src/methods/task_settings/).
    #[arg(long)]
    pub policy_steps: Option<usize>,
    #[arg(long, default_value_t = 50)]
    pub reward_epochs: usize,
    /// Motion-history lags of the policies, as for `fpl policy train --history`.
    #[arg(long, default_value = "none")]
    pub history: String,
    /// (task, seed) groups run in parallel (policy training uses one core well).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
}

/// The experiment's settings from the arguments.
pub fn config(args: &ExperimentArgs) -> anyhow::Result<ExperimentConfig> {
    let mut c = ExperimentConfig::paper(args.task.kinds(), args.seeds);
    if let Some(m) = &args.methods {
        c.methods = m.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect();
    }
    c.demos = args.demos;
    c.pairs = args.pairs;
    c.rollouts = args.rollouts;
    c.eval_episodes = args.eval_episodes;
    c.policy_steps = args.policy_steps;
    c.reward_epochs = args.reward_epochs;
    c.history = super::policy::parse_lags(&args.history)?;
    c.validate()?;
    Ok(c)
}

/// Runs the experiment; returns the report to print (the table and where the files are).
pub fn run(args: &ExperimentArgs) -> anyhow::Result<String> {
    let config = config(args)?;
    let started = Instant::now();
    let log = |line: &str| eprintln!("[{:>7.1}s] {line}", started.elapsed().as_secs_f64());
    let results = experiment::run(&args.out, &config, args.jobs, &log)?;
    let plots = super::plots::write_all(&args.out, &results)?;
    let mut report = experiment::table_markdown(&results);
    report += &format!(
        "\nwrote {}/results.csv, results.json, table.md and {} plots ({}) in {:.1} s\n",
        args.out.display(),
        plots.len(),
        plots.join(", "),
        started.elapsed().as_secs_f64()
    );
    Ok(report)
}
