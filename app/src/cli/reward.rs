//! `fpl reward train|score|curve|localize`: train the axis-conditioned reward model, print per-axis
//! score summaries, print or write an episode's per-step reward curve, and measure where each axis
//! puts its credit.

use std::path::Path;

use anyhow::{Context as _, bail};
use fpl_core::axes::{EmbeddingCache, PolicyAxes};
use fpl_core::data::Project;
use fpl_core::reward::{self, CondKey, RewardOptions, Sequences};

/// Makes sure every text the model needs (and `extra`) is embedded (cached in the project).
pub fn embeddings(project: &Project, extra: &[&str]) -> anyhow::Result<EmbeddingCache> {
    Ok(reward::embeddings(project, extra)?)
}

/// Trains and saves a model; returns the report.
pub fn train(project_dir: &Path, mode: super::args::ModeArg, opts: &RewardOptions) -> anyhow::Result<String> {
    let conditioning = mode.conditioning();
    let epochs = opts.epochs;
    if epochs == 0 {
        bail!("--epochs must be at least 1");
    }
    let project = Project::open(project_dir)?;
    let cache = embeddings(&project, &[])?;
    let opts = RewardOptions { conditioning, ..opts.clone() };
    let bar = super::progress_bar(epochs as u64, "reward");
    let axes = PolicyAxes::load(project.root())?
        .map(|l| l.names().iter().map(|s| (*s).to_owned()).collect::<Vec<_>>())
        .unwrap_or_default();
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |r| {
        let accs: Vec<String> = r
            .val_acc
            .iter()
            .zip(&axes)
            .map(|(a, n)| format!("{n} {}", a.map_or("-".into(), |a| format!("{a:.2}"))))
            .collect();
        bar.set_message(format!("loss {:.3} | {}", r.train_loss, accs.join(" | ")));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let mut out = format!(
        "trained {} ({} mode) on {} comparisons from {} pairs, validated on {} comparisons from {} pairs\n",
        trained.name,
        mode.name(),
        trained.labels_train,
        trained.stats.n_train_pairs,
        trained.labels_val,
        trained.stats.n_val_pairs
    );
    out += &format!(
        "best epoch {} of {}; validation accuracy per axis:\n",
        trained.outcome.best_epoch,
        trained.outcome.reports.len()
    );
    for (n, a) in trained.stats.axes.iter().zip(&trained.stats.val_acc) {
        out += &format!("  {n:<28} {}\n", a.map_or("no validation labels".into(), |a| format!("{a:.3}")));
    }
    if let Some(s) = &trained.outcome.stopped {
        out += &format!("warning: {s}\n");
    }
    out += &format!("saved to {}\n", trained.dir.display());
    Ok(out)
}

/// Per-axis summaries of the current model's scores (or of one typed axis, text mode).
pub fn score(project_dir: &Path, axis: Option<&str>) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let loaded = reward::load(&project, None)?;
    let mut out = format!("model {} ({}), {} episodes\n", loaded.name, loaded.stats.mode, loaded.scores.returns.len());
    out += &format!("{:<28} {:>10} {:>10} {:>10} {:>10}\n", "axis", "mu", "sigma", "min", "max");
    let mut rows: Vec<(String, Vec<f32>)> = Vec::new();
    for (i, n) in loaded.stats.axes.iter().enumerate() {
        rows.push((n.clone(), loaded.scores.returns.values().map(|r| r[i]).collect()));
    }
    if let Some(text) = axis {
        let cond = cond_for(&project, &loaded, text)?;
        let cache = embeddings(&project, &[text])?;
        let table = cache.map();
        let seqs = Sequences::load(
            &project,
            loaded.model.config.stride,
            Some((loaded.model.config.obs_mean.clone(), loaded.model.config.obs_std.clone())),
        )?;
        let ids: Vec<&str> = seqs.tokens.keys().map(String::as_str).collect();
        let rs = loaded.model.curves(&seqs, &ids, &cond, table)?.into_iter().map(|(_, r)| r).collect();
        rows = vec![(format!("'{text}'"), rs)];
    }
    for (n, rs) in rows {
        let mu = rs.iter().sum::<f32>() / rs.len().max(1) as f32;
        let sd = (rs.iter().map(|r| (r - mu).powi(2)).sum::<f32>() / rs.len().max(1) as f32).sqrt();
        let (lo, hi) = rs.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &r| (a.min(r), b.max(r)));
        out += &format!("{n:<28} {mu:>10.3} {sd:>10.3} {lo:>10.3} {hi:>10.3}\n");
    }
    Ok(out)
}

/// The condition that scores `text`: a policy axis it names, else the free text (text mode only).
pub fn cond_for(project: &Project, loaded: &reward::LoadedReward, text: &str) -> anyhow::Result<CondKey> {
    Ok(reward::cond_for(project, loaded, text)?)
}

/// The per-step curve of one episode along `axis` as CSV (step, g, cumulative).
pub fn curve(project_dir: &Path, episode: &str, axis: &str) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    if project.episode_meta(episode).is_none() {
        bail!("{}: no episode '{episode}'", project_dir.display());
    }
    let loaded = reward::load(&project, None)?;
    let cond = cond_for(&project, &loaded, axis)?;
    let cache = embeddings(&project, &[axis])?;
    let table = cache.map();
    let cfg = &loaded.model.config;
    let seqs = Sequences::load_only(
        &project,
        Some(&[episode]),
        cfg.stride,
        Some((cfg.obs_mean.clone(), cfg.obs_std.clone())),
    )?;
    let (g, r) = loaded.model.curves(&seqs, &[episode], &cond, table)?.pop().context("no curve")?;
    let mut out = format!("# episode {episode}, axis '{axis}', model {}, r = {r:.4}\nstep,g,cumulative\n", loaded.name);
    let len = project.episode_meta(episode).map_or(0, |m| m.len);
    let mut acc = 0.0;
    for (step, v) in seqs.token_steps(len).into_iter().zip(&g) {
        acc += v;
        out += &format!("{step},{v:.6},{acc:.6}\n");
    }
    Ok(out)
}

/// `fpl reward localize`: per axis, its event, how many episodes have it, the share whose largest
/// per-step reward |g| lies within `window` steps of the event, and the median and mean offsets.
pub fn localize(project_dir: &Path, model: Option<&str>, window: i64) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let m = crate::inspect::load_model(&project, model).map_err(anyhow::Error::msg)?;
    let mut out = format!(
        "model {} (stride {}): the step of the largest |g| against each axis's event, window +/-{window} steps\n\n",
        m.name(),
        m.stride()
    );
    out += &format!("| axis | event | episodes with it | within +/-{window} | median offset | mean |offset| |\n");
    out += "|---|---|---|---|---|---|\n";
    for (axis, l) in m.axes().iter().zip(&m.localization) {
        let share = l.share_within(window).map_or("–".into(), |s| format!("{:.0}%", 100.0 * s));
        let median = l.median_offset().map_or("–".into(), |d| format!("{d:+}"));
        out += &format!(
            "| {axis} | {} | {} | {share} | {median} | {:.1} |\n",
            l.event.as_deref().unwrap_or("none"),
            l.n,
            l.mean_abs
        );
    }
    out += "\nOffsets (peak step - event step), sorted, per axis:\n";
    for (axis, l) in m.axes().iter().zip(&m.localization) {
        let q = |p: f64| l.quantile(p).map_or("–".into(), |d| format!("{d:+}"));
        out += &format!(
            "  {axis}: min {} p10 {} p25 {} p50 {} p75 {} p90 {} max {}\n",
            q(0.0),
            q(0.1),
            q(0.25),
            q(0.5),
            q(0.75),
            q(0.9),
            q(1.0)
        );
    }
    Ok(out)
}
