//! `fpl demos`: generate the scripted demo dataset of a task into a project folder.

use std::path::Path;

use anyhow::{Context as _, bail};
use fpl_core::data::{Project, Source, TaskKind};
use fpl_core::sim::{DemoSummary, generate_demos, make_task, summarize};

/// Generates `n` demos and stores them in `project_dir` (creating the project if needed).
/// Existing demos are replaced only with `force`; a project of another task is refused.
pub fn run(kind: TaskKind, n: usize, seed: u64, project_dir: &Path, force: bool) -> anyhow::Result<String> {
    if n == 0 {
        bail!("--n must be at least 1");
    }
    let mut project = Project::open_or_create(project_dir, kind)
        .with_context(|| format!("cannot use {} as a {kind} project", project_dir.display()))?;
    let existing = project.episodes().iter().filter(|m| m.source == Source::Demo).count();
    if existing > 0 && !force {
        bail!(
            "{} already holds {existing} demos; pass --force to replace them (rollouts and labels are kept)",
            project_dir.display()
        );
    }
    let bar = super::progress_bar(n as u64, "demos");
    let episodes = generate_demos(kind, n, seed, &|_| bar.inc(1))?;
    bar.finish_and_clear();
    // Only now that the new demos exist are the old ones replaced.
    if existing > 0 {
        project.remove_episodes(|m| m.source == Source::Demo)?;
    }
    project.add_episodes(&episodes)?;
    project.save_scene(&make_task(kind)?.scene())?;
    Ok(format_summary(kind, &summarize(&episodes), project_dir))
}

/// The summary table `fpl demos` prints.
pub fn format_summary(kind: TaskKind, s: &DemoSummary, dir: &Path) -> String {
    let mut out = format!("{} demos of {kind} in {}\n", s.total.count, dir.display());
    out += &format!(
        "{:<18} {:>6} {:>10} {:>10} {:>6} {:>7} {:>6}\n",
        "mode", "count", "intended", "success", "min", "median", "max"
    );
    for m in s.modes.iter().chain(std::iter::once(&s.total)) {
        let pct = |k: usize| if m.count == 0 { 0.0 } else { 100.0 * k as f64 / m.count as f64 };
        out += &format!(
            "{:<18} {:>6} {:>9.1}% {:>9.1}% {:>6} {:>7} {:>6}\n",
            m.mode,
            m.count,
            pct(m.intended_ok),
            pct(m.task_success),
            m.len_min,
            m.len_median,
            m.len_max
        );
    }
    out += "intended = did what the expert meant (nut on its peg; every object it meant to place in its compartment); \
            success = success of the task itself; lengths in control steps (20 Hz)\n";
    out
}
