//! `fpl loop`: the paper's Algorithm 1 on a project, with the simulated annotator.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use fpl_core::data::Project;
use fpl_core::eval::iterate::{IterateOptions, iterate};

/// Runs the iterations; returns a table of what each produced.
pub fn run(project: &Path, opts: &IterateOptions) -> anyhow::Result<String> {
    let mut p = Project::open(project)?;
    let started = Instant::now();
    let mut log = |line: &str| eprintln!("[{:>7.1}s] {line}", started.elapsed().as_secs_f64());
    let reports = iterate(&mut p, opts, &mut log)?;
    let mut out = String::from(
        "| iteration | pairs (new / all) | reward model | policy | success | throughput | target |\n|---|---|---|---|---|---|---|\n",
    );
    for r in &reports {
        let target: Vec<String> = r.axes.iter().zip(&r.target).map(|(a, v)| format!("{a}={v:+.2}")).collect();
        let _ = writeln!(
            out,
            "| {} | {} / {} | {} | {} | {:.2} | {:.2} | {} |",
            r.iteration,
            r.pairs_added,
            r.pairs_total,
            r.reward_model,
            r.policy_id,
            r.metrics.success,
            r.metrics.throughput,
            target.join(", ")
        );
    }
    Ok(out)
}
