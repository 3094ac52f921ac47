//! `fpl reward train|score|curve|localize`: train the axis-conditioned reward model, print per-axis
//! score summaries, print or write an episode's per-step reward curve, and measure where each axis
//! puts its credit.

use std::path::Path;

use anyhow::{Context as _, bail};
use fpl_core::axes::{EmbeddingCache, PolicyAxes};
use fpl_core::data::{EpisodeMeta, PreferenceStore, Project};
use fpl_core::eval::localization::{self, AxisLocalization};
use fpl_core::eval::{chance, periodic};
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
    let bar = super::progress_bar(opts.most_epochs() as u64, "reward");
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
        "trained {} ({} mode) on {} comparisons{} from {} pairs, validated on {} comparisons from {} pairs\n",
        trained.name,
        mode.name(),
        trained.labels_train,
        if trained.stats.ties { format!(" ({} of them ties)", trained.ties_train) } else { String::new() },
        trained.stats.n_train_pairs,
        trained.labels_val,
        trained.stats.n_val_pairs
    );
    let kept = if trained.stats.keep_last { "kept the last epoch" } else { "best epoch" };
    out += &format!(
        "{kept} {} of {}; validation accuracy per axis:\n",
        trained.stats.best_epoch,
        trained.outcome.reports.len()
    );
    for (n, a) in trained.stats.axes.iter().zip(&trained.stats.val_acc) {
        out += &format!("  {n:<28} {}\n", a.map_or("no validation labels".into(), |a| format!("{a:.3}")));
    }
    if trained.stats.refit {
        out += &format!(
            "refitted on all {} pairs for {} epochs; the saved weights are the refit's\n",
            trained.stats.n_pairs(),
            trained.stats.best_epoch
        );
    }
    if let Some(s) = &trained.outcome.stopped {
        out += &format!("warning: {s}\n");
    }
    if !trained.stale.is_empty() {
        out += &format!(
            "warning: {} stale labels left out (an episode changed since it was judged): {}\n",
            trained.stale.len(),
            trained.stale.join(", ")
        );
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

/// A model to compare with: a model of this project by name, or a model folder of another project
/// with the same episodes (`OTHER/models/NAME`, as the experiment's single-preference project has).
pub(crate) fn compare_model(project: &Project, name_or_dir: &str) -> anyhow::Result<crate::inspect::ModelCurves> {
    if crate::inspect::list_models(project.root()).iter().any(|m| m == name_or_dir) {
        return crate::inspect::load_model(project, Some(name_or_dir)).map_err(anyhow::Error::msg);
    }
    let dir = Path::new(name_or_dir);
    let (Some(name), Some(root)) = (dir.file_name().and_then(|n| n.to_str()), dir.parent().and_then(Path::parent))
    else {
        bail!("--compare {name_or_dir}: neither a model of {} nor a model folder", project.root().display());
    };
    if !dir.join("config.json").is_file() {
        bail!(
            "--compare {name_or_dir}: neither a model of {} nor a model folder (no config.json)",
            project.root().display()
        );
    }
    let other = Project::open(root).with_context(|| format!("--compare {name_or_dir}: the model's project"))?;
    crate::inspect::load_model(&other, Some(name)).map_err(anyhow::Error::msg)
}

/// Model `b`'s curves measured against `a`'s axes' events on `episodes`: b's curve of the same
/// axis where b has it, else its first (a single-preference model's one "overall" axis).
fn against(
    episodes: &[&EpisodeMeta],
    a: &crate::inspect::ModelCurves,
    b: &crate::inspect::ModelCurves,
) -> Vec<AxisLocalization> {
    let pick: Vec<usize> = a.axes().iter().map(|x| b.axes().iter().position(|y| y == x).unwrap_or(0)).collect();
    let curves: std::collections::HashMap<String, Vec<Vec<f32>>> = b
        .curves
        .iter()
        .filter(|(_, c)| !c.is_empty())
        .map(|(id, c)| (id.clone(), pick.iter().map(|&i| c.get(i).cloned().unwrap_or_default()).collect()))
        .collect();
    localization::localization_over(episodes, a.axes(), &curves, b.stride())
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |v| format!("{:.0}%", 100.0 * v))
}

/// One set of episodes ("all" or "held-out"): the model's measures, the compared model's, and the
/// chance levels.
struct Block {
    label: String,
    scored: chance::Scored,
    compare: Option<Vec<AxisLocalization>>,
}

/// Per axis, one row each for the model, the compared model, the timing-only predictor and the
/// uniform chance (the last two at the model's stride).
fn table(axes: &[String], block: &Block, names: (&str, Option<&str>), window: i64) -> String {
    let mut out = format!(
        "| axis | measured | event | episodes with it | peak within +/-{window} | median offset | mean |offset| | |g| within +/-{} of the event | |g| on the right object's handling (episodes) |\n",
        localization::WINDOW
    );
    out += "|---|---|---|---|---|---|---|---|---|\n";
    let c = &block.scored.chance;
    let row = |axis: &str, of: &str, l: &AxisLocalization| {
        let median = l.median_offset().map_or("–".into(), |d| format!("{d:+}"));
        format!(
            "| {axis} | {of} | {} | {} | {} | {median} | {:.1} | {} | {} ({}) |\n",
            l.event.as_deref().unwrap_or("none"),
            l.n,
            pct(l.share_within(window)),
            l.mean_abs,
            pct(l.mean_event_share()),
            pct(l.mean_handling_share()),
            l.handling_shares.len()
        )
    };
    for (i, axis) in axes.iter().enumerate() {
        out += &row(axis, names.0, &block.scored.model[i]);
        if let (Some(name), Some(l)) = (names.1, &block.compare) {
            out += &row(axis, name, &l[i]);
        }
        let timing = c.medians[i]
            .map_or_else(|| "timing-only (no event in training)".into(), |s| format!("timing-only (step {s})"));
        out += &row(axis, &timing, &c.timing[i]);
        let u = &c.uniform[i];
        out += &format!(
            "| {axis} | uniform chance | {} | {} | {} | – | – | {} | {} ({}) |\n",
            u.event.as_deref().unwrap_or("none"),
            u.n,
            pct(u.peak_within),
            pct(u.event_share),
            pct(u.handling_share),
            u.handling_n
        );
    }
    out
}

fn rows_json(axes: &[String], locs: &[AxisLocalization], window: i64) -> Vec<serde_json::Value> {
    axes.iter()
        .zip(locs)
        .map(|(axis, l)| {
            serde_json::json!({
                "axis": axis,
                "event": l.event,
                "episodes": l.n,
                "peak_within_window": l.share_within(window),
                "median_offset": l.median_offset(),
                "mean_abs_offset": l.mean_abs,
                "mean_event_share": l.mean_event_share(),
                "mean_handling_share": l.mean_handling_share(),
                "handling_episodes": l.handling_shares.len(),
                "offsets": l.offsets,
            })
        })
        .collect()
}

fn json_of(name: &str, stride: usize, axes: &[String], locs: &[AxisLocalization], window: i64) -> serde_json::Value {
    serde_json::json!({
        "model": name,
        "stride": stride,
        "window": window,
        "event_window": localization::WINDOW,
        "axes": rows_json(axes, locs, window),
    })
}

/// The timing-only and the uniform rows of `c` as JSON, keyed as the model's rows are.
fn chance_json(axes: &[String], c: &chance::ChanceLevels, window: i64) -> (serde_json::Value, serde_json::Value) {
    let mut timing = rows_json(axes, &c.timing, window);
    for (row, median) in timing.iter_mut().zip(&c.medians) {
        row["median_event_step"] = serde_json::json!(median);
    }
    let uniform: Vec<serde_json::Value> = axes
        .iter()
        .zip(&c.uniform)
        .map(|(axis, u)| {
            serde_json::json!({
                "axis": axis,
                "event": u.event,
                "episodes": u.n,
                "peak_within_window": u.peak_within,
                "mean_event_share": u.event_share,
                "mean_handling_share": u.handling_share,
                "handling_episodes": u.handling_n,
            })
        })
        .collect();
    (serde_json::json!({ "axes": timing }), serde_json::json!({ "axes": uniform }))
}

/// How near its event (steps, either side) an axis's largest per-step reward counts as placed.
pub const PEAK_WINDOW: i64 = 10;

/// `fpl reward localize`: per axis, its event, how many episodes have it, (a) the share whose
/// largest per-step reward |g| lies within [`PEAK_WINDOW`] steps of the event and the offsets, (b) the
/// share of |g| near the event, (c) the share on the right object's handling window; with
/// `compare`, the same for another model's curves against the same events. Beside them, the chance
/// levels (`fpl_core::eval::chance`: a timing-only predictor at each axis's median event step over
/// the training episodes, and a uniform g); all on every episode and again on the held-out ones
/// (in no training pair of the project's store). JSON: the top level is "all" (as before, plus
/// `timing_only`, `uniform`, `episodes`, `training_episodes`), `held_out` the same for the
/// held-out episodes.
pub fn localize(project_dir: &Path, model: Option<&str>, compare: Option<&str>, json: bool) -> anyhow::Result<String> {
    let window = PEAK_WINDOW;
    let project = Project::open(project_dir)?;
    let m = crate::inspect::load_model(&project, model).map_err(anyhow::Error::msg)?;
    let other = compare.map(|c| compare_model(&project, c)).transpose()?;
    let store = PreferenceStore::open(&project.prefs_path())?;
    let (pairs, _) = project.training_pairs(&store);
    let (training, held_out) = chance::split_by_pairs(project.episodes(), pairs);
    let all: Vec<&EpisodeMeta> = project.episodes().iter().collect();
    let block = |label: String, episodes: &[&EpisodeMeta]| Block {
        label,
        scored: chance::scored(episodes, &training, m.axes(), &m.curves, m.stride(), window),
        compare: other.as_ref().map(|o| against(episodes, &m, o)),
    };
    let ripple = periodic::axis_shares(&m.curves, m.axes().len(), m.stride());
    let blocks = [
        block(format!("all ({} episodes)", all.len()), &all),
        block(format!("held-out ({} episodes in no training pair)", held_out.len()), &held_out),
    ];
    if json {
        let of = |b: &Block| {
            let mut v = json_of(m.name(), m.stride(), m.axes(), &b.scored.model, window);
            if let (Some(o), Some(l)) = (&other, &b.compare) {
                v["compare"] = json_of(o.name(), o.stride(), m.axes(), l, window);
                v["compare"]["model_axes"] = serde_json::json!(o.axes());
            }
            (v["timing_only"], v["uniform"]) = chance_json(m.axes(), &b.scored.chance, window);
            v["episodes"] = serde_json::json!(b.scored.episodes);
            v["training_episodes"] = serde_json::json!(training.len());
            v
        };
        let mut out = of(&blocks[0]);
        out["held_out"] = of(&blocks[1]);
        out["periodic_share"] = serde_json::json!({
            "period_under_steps": periodic::PERIOD_STEPS,
            "first_steps": periodic::SPAN_STEPS,
            "axes": m.axes().iter().zip(&ripple).map(|(a, s)| serde_json::json!({ "axis": a, "share": s })).collect::<Vec<_>>(),
        });
        return Ok(serde_json::to_string_pretty(&out)? + "\n");
    }
    let mut out = format!(
        "model {} (stride {}): where each axis's per-step reward |g| lies against the axis's event\n",
        m.name(),
        m.stride()
    );
    if let Some(o) = &other {
        out += &format!(
            "compared with model {} (axes: {}), its curves against the same events\n",
            o.name(),
            o.axes().join(", ")
        );
    }
    out += &format!(
        "chance levels: timing-only puts the peak at the axis's median event step over the {} training episodes \
         (in some training pair); uniform chance spreads g evenly over the token steps\n",
        training.len()
    );
    // The compared model is named by the path given: two projects' models often share a name.
    let compared = compare.map(|c| format!("compared: {c}"));
    let names = (m.name(), compared.as_deref());
    for b in &blocks {
        out += &format!("\n## {}\n\n", b.label);
        out +=
            &if b.scored.episodes == 0 { "no episodes here\n".to_owned() } else { table(m.axes(), b, names, window) };
    }
    out += &format!(
        "\nA ripple every episode shares: the share of the per-step reward's power in the mean curve over \
         the episodes at periods under {} steps (first {} steps; 0% is none, a shared sine is 100%)\n",
        periodic::PERIOD_STEPS,
        periodic::SPAN_STEPS
    );
    for (axis, s) in m.axes().iter().zip(&ripple) {
        out += &format!("  {axis}: {}\n", s.map_or_else(|| "–".into(), |v| format!("{:.1}%", 100.0 * v)));
    }
    out += "\nOffsets (peak step - event step), sorted, per axis (all episodes):\n";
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
