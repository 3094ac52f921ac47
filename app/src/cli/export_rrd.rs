//! `fpl export-rrd`: recorded episodes (scene, body transforms, action, targets, events and the
//! current reward model's per-axis curves) written to an `.rrd` file for the Rerun viewer.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use fpl_core::data::Project;
use fpl_core::record::{EpisodeRewards, Recorder, log_episode, read_rrd};

/// Writes episode `episode` (or every episode with `all`) of the project in `root` to `out`
/// (default `<project>/recordings/<id or all>.rrd`); returns a report naming the file.
pub fn run(root: &Path, episode: Option<&str>, all: bool, out: Option<&Path>) -> anyhow::Result<String> {
    let project = Project::open(root).with_context(|| format!("cannot open {}", root.display()))?;
    let ids: Vec<String> = match (episode, all) {
        (Some(id), false) => {
            if project.episode_meta(id).is_none() {
                anyhow::bail!("{}: no episode '{id}' in the project", root.display());
            }
            vec![id.to_owned()]
        }
        (None, true) => project.episodes().iter().map(|m| m.id.clone()).collect(),
        _ => anyhow::bail!("give exactly one of --episode ID or --all"),
    };
    let scene = project.scene().with_context(|| format!("{}: the project has no scene", root.display()))?;
    let path: PathBuf = out
        .map_or_else(|| root.join("recordings").join(format!("{}.rrd", episode.unwrap_or("all"))), Path::to_path_buf);
    let model = fpl_core::reward::current_model(root);
    let stride = match &model {
        Some(m) => {
            let cfg: fpl_core::reward::RewardConfig = fpl_core::data::read_json(
                &fpl_core::reward::model_dir(root, m).join("config.json"),
                "model configuration",
            )?;
            Some((cfg.stride, cfg.axes))
        }
        None => None,
    };
    let mut rec = Recorder::to_file(&path)?;
    let mut with_curves = 0;
    for id in &ids {
        let ep = project.load_episode(id)?;
        let rewards = match (&model, &stride) {
            (Some(m), Some((s, axes))) => fpl_core::reward::load_curves(root, m, id).ok().map(|curves| {
                let steps = crate::inspect::token_steps(ep.meta.len, *s);
                EpisodeRewards { axes: axes.clone(), curves, steps }
            }),
            _ => None,
        };
        with_curves += usize::from(rewards.is_some());
        if all {
            rec.set_prefix(&format!("episodes/{}", fpl_core::record::entity_name(id)));
        }
        log_episode(&rec, &scene, &ep, rewards.as_ref())?;
    }
    rec.finish()?;
    let summary = read_rrd(&path)?;
    Ok(format!(
        "wrote {} episodes ({} with reward curves{}) to {}: {} entities, {} rows\n",
        ids.len(),
        with_curves,
        model.map_or_else(|| ", no reward model".to_owned(), |m| format!(" from {m}")),
        path.display(),
        summary.rows_per_entity.len() + summary.static_rows_per_entity.len(),
        summary.rows_per_entity.values().sum::<usize>()
    ))
}
