//! `fpl demos`: generate the scripted demo dataset of a task into a project folder.

use std::path::Path;

use anyhow::{Context as _, bail};
use std::collections::{HashMap, HashSet};

use fpl_core::data::{Episode, PreferenceStore, Project, Source, TaskKind};
use fpl_core::sim::expert::DemoMix;
use fpl_core::sim::{DemoSummary, generate_demos_mix, make_task, summarize};

/// Generates `n` demos and stores them in `project_dir` (creating the project if needed).
/// Existing demos are replaced only with `force`; a project of another task is refused.
/// Labels on a demo whose content the replacement changes would then judge other episodes than
/// the ones they were given on: that is refused, unless `discard_labels` retracts them (they stay
/// in the store's history).
pub fn run(kind: TaskKind, n: usize, seed: u64, project_dir: &Path, force: bool) -> anyhow::Result<String> {
    run_with(kind, n, seed, project_dir, force, false, DemoMix::Placed)
}

/// [`run`], with `--discard-labels` and `--mix`.
pub fn run_with(
    kind: TaskKind,
    n: usize,
    seed: u64,
    project_dir: &Path,
    force: bool,
    discard_labels: bool,
    mix: DemoMix,
) -> anyhow::Result<String> {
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
    let episodes = generate_demos_mix(kind, n, seed, mix, &|_| bar.inc(1))?;
    bar.finish_and_clear();
    let stale = if existing > 0 { stale_pairs(&project, &episodes)? } else { Vec::new() };
    if !stale.is_empty() && !discard_labels {
        bail!(
            "{}: {} labelled pairs name demos that these settings would change or remove (e.g. {}); \
             nothing was replaced. Pass --discard-labels to retract them (they stay in the store's history), \
             or regenerate with the seed and count the demos were made with",
            project_dir.display(),
            stale.len(),
            stale[0].1
        );
    }
    if !stale.is_empty() {
        let mut store = PreferenceStore::open(&project.prefs_path())?;
        for (id, _) in &stale {
            store.retract(id, "fpl demos --discard-labels")?;
        }
    }
    // Only now that the new demos exist are the old ones replaced.
    if existing > 0 {
        project.remove_episodes(|m| m.source == Source::Demo)?;
    }
    project.add_episodes(&episodes)?;
    project.set_demo_seed(Some(seed))?;
    project.save_scene(&make_task(kind)?.scene())?;
    Ok(format_summary(kind, &summarize(&episodes), project_dir))
}

/// Whether two episodes recorded the same thing: steps, observations, actions, poses, events and
/// outcome (the expert's plan is left out: its decimals do not survive JSON to the last bit).
fn same_recording(a: &Episode, b: &Episode) -> bool {
    let (m, n) = (&a.meta, &b.meta);
    a.observations == b.observations
        && a.actions == b.actions
        && a.poses == b.poses
        && (m.len, m.seed, m.success) == (n.len, n.seed, n.success)
        && m.events == n.events
        && m.outcome == n.outcome
}

/// The active pairs that name a demo that `new` changes or drops: (pair id, the episode's id).
fn stale_pairs(project: &Project, new: &[Episode]) -> anyhow::Result<Vec<(String, String)>> {
    let store = PreferenceStore::open(&project.prefs_path())?;
    let demos: HashSet<&str> =
        project.episodes().iter().filter(|m| m.source == Source::Demo).map(|m| m.id.as_str()).collect();
    let new: HashMap<&str, &Episode> = new.iter().map(|e| (e.meta.id.as_str(), e)).collect();
    let mut same: HashMap<String, bool> = HashMap::new();
    let mut stale = Vec::new();
    for p in store.active_pairs() {
        for id in [&p.a, &p.b] {
            if !demos.contains(id.as_str()) {
                continue;
            }
            let unchanged = *same.entry(id.clone()).or_insert_with(|| {
                new.get(id.as_str()).is_some_and(|e| project.load_episode(id).is_ok_and(|old| same_recording(&old, e)))
            });
            if !unchanged {
                stale.push((p.id.clone(), id.clone()));
                break;
            }
        }
    }
    Ok(stale)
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
    out += &format!(
        "\n{:<22} {:>6} {:>5} {:>5} {:>7} {:>5} {:>5}\n",
        "event (kind #k)", "demos", "min", "q25", "median", "q75", "max"
    );
    for e in &s.events {
        out += &format!(
            "{:<22} {:>6} {:>5} {:>5} {:>7} {:>5} {:>5}\n",
            e.event, e.count, e.min, e.q25, e.median, e.q75, e.max
        );
    }
    out
}
