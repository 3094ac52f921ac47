//! `fpl experiment`: runs (or resumes) the paper's simulation comparison and writes its tables
//! and plots into the output folder.

use std::path::Path;
use std::time::Instant;

use anyhow::bail;
use fpl_core::data::TaskKind;
use fpl_core::eval::experiment::{self, ExperimentConfig};

/// What the command line asked for.
pub struct ExperimentArgs<'a> {
    pub task: &'a str,
    pub seeds: usize,
    pub out: &'a Path,
    pub methods: Option<&'a str>,
    pub demos: Option<usize>,
    pub pairs: Option<usize>,
    pub rollouts: usize,
    pub eval_episodes: usize,
    pub policy_steps: usize,
    pub reward_epochs: usize,
    pub history: Vec<usize>,
    /// (task, seed) groups run at once.
    pub jobs: usize,
}

/// The tasks of `--task`.
pub fn parse_tasks(text: &str) -> anyhow::Result<Vec<TaskKind>> {
    Ok(match text.trim() {
        "all" => vec![TaskKind::BimodalSquare, TaskKind::ObjectRearrangement],
        "bimodal-square" => vec![TaskKind::BimodalSquare],
        "object-rearrangement" => vec![TaskKind::ObjectRearrangement],
        other => bail!("unknown task '{other}' (known: bimodal-square, object-rearrangement, all)"),
    })
}

/// The experiment's settings from the arguments.
pub fn config(args: &ExperimentArgs<'_>) -> anyhow::Result<ExperimentConfig> {
    let mut c = ExperimentConfig::paper(parse_tasks(args.task)?, args.seeds);
    if let Some(m) = args.methods {
        c.methods = m.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect();
    }
    c.demos = args.demos;
    c.pairs = args.pairs;
    c.rollouts = args.rollouts;
    c.eval_episodes = args.eval_episodes;
    c.policy_steps = args.policy_steps;
    c.reward_epochs = args.reward_epochs;
    c.history.clone_from(&args.history);
    c.validate()?;
    Ok(c)
}

/// Runs the experiment; returns the report to print (the table and where the files are).
pub fn run(args: &ExperimentArgs<'_>) -> anyhow::Result<String> {
    let config = config(args)?;
    let started = Instant::now();
    let log = |line: &str| eprintln!("[{:>7.1}s] {line}", started.elapsed().as_secs_f64());
    let results = experiment::run(args.out, &config, args.jobs, &log)?;
    let plots = super::plots::write_all(args.out, &results)?;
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
