//! What the Inspect view shows, computed off the UI thread: a reward model with the per-step
//! curves g_t of every episode of the project (read once from the model folder and kept in memory,
//! so a new episode's curves are a lookup), the localization of each axis against the episode's
//! events and the ripple every episode's curve shares, and text probes scored live by the model.

use std::collections::HashMap;

use fpl_core::data::Project;
use fpl_core::reward::folder::{RewardStats, models_dir};
use fpl_core::reward::{self, CondKey, LoadedReward, Sequences};

pub use fpl_core::eval::localization::AxisLocalization;
use fpl_core::eval::{localization, periodic};
pub use fpl_core::reward::token_steps;

/// A reward model with the curves of the project's episodes.
pub struct ModelCurves {
    pub name: String,
    /// Axes, dataset statistics and validation accuracy.
    pub stats: RewardStats,
    /// Observation steps between tokens.
    pub stride: usize,
    /// A text-conditioned model (scores any phrasing).
    pub text: bool,
    /// The network itself, for the text probe; None for curves precomputed into a web bundle.
    pub reward: Option<LoadedReward>,
    /// Episode id -> one curve g per policy axis (one value per token).
    pub curves: HashMap<String, Vec<Vec<f32>>>,
    /// Per policy axis: how far the largest |g| lies from the axis's event, over the project.
    pub localization: Vec<AxisLocalization>,
    /// Per policy axis: the share of its curves' power in a ripple every episode shares
    /// ([`fpl_core::eval::periodic`]).
    pub periodic: Vec<Option<f64>>,
}

impl ModelCurves {
    /// A model known only by its statistics and precomputed curves (a web bundle): no probe.
    pub fn precomputed(
        project: &Project,
        name: String,
        stats: RewardStats,
        stride: usize,
        text: bool,
        curves: HashMap<String, Vec<Vec<f32>>>,
    ) -> Self {
        let localization = localization::project_localization(project, &stats.axes, &curves, stride);
        let periodic = periodic::axis_shares(&curves, stats.axes.len(), stride);
        Self { name, stats, stride, text, reward: None, curves, localization, periodic }
    }

    /// The model's name (folder under `models/`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The policy axes the model scores.
    pub fn axes(&self) -> &[String] {
        &self.stats.axes
    }

    /// Observation steps between tokens.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// True for a text-conditioned model (scores any phrasing).
    pub fn is_text(&self) -> bool {
        self.text
    }
}

/// The reward models of a project (folders under `models/` with a `config.json`), sorted.
pub fn list_models(root: &std::path::Path) -> Vec<String> {
    let Ok(dir) = std::fs::read_dir(models_dir(root)) else { return Vec::new() };
    let mut names: Vec<String> = dir
        .flatten()
        .filter(|e| e.path().join("config.json").is_file())
        .filter_map(|e| e.file_name().to_str().map(str::to_owned))
        .collect();
    names.sort();
    names
}

/// Loads model `name` (or the current one), refusing a model that does not fit the project, and
/// its curves of every episode (recomputed when the folder has none).
pub fn load_model(project: &Project, name: Option<&str>) -> Result<ModelCurves, String> {
    let reward = reward::load(project, name).map_err(|e| format!("model refused: {e}"))?;
    let path = models_dir(project.root()).join(&reward.name).join("curves.safetensors");
    let curves = match read_curves(&path, reward.stats.axes.len()) {
        Ok(c) if !c.is_empty() => c,
        _ => recompute(project, &reward)?,
    };
    let stride = reward.model.config.stride;
    let localization = localization::project_localization(project, &reward.stats.axes, &curves, stride);
    let periodic = periodic::axis_shares(&curves, reward.stats.axes.len(), stride);
    Ok(ModelCurves {
        name: reward.name.clone(),
        stats: reward.stats.clone(),
        stride,
        text: reward.model.config.net.conditioning == reward::Conditioning::Text,
        reward: Some(reward),
        curves,
        localization,
        periodic,
    })
}

/// Per-step curves written by `fpl reward train` (`curves.safetensors`: one `[axes, tokens]`
/// tensor per episode id, one row per axis of the model: `axes` rows).
pub fn read_curves(path: &std::path::Path, axes: usize) -> Result<HashMap<String, Vec<Vec<f32>>>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    reward::curves::decode_file(&bytes, Some(axes)).map_err(|e| format!("{}: {e}", path.display()))
}

fn recompute(project: &Project, r: &LoadedReward) -> Result<HashMap<String, Vec<Vec<f32>>>, String> {
    let cfg = &r.model.config;
    let seqs = Sequences::load(project, cfg.stride, Some((cfg.obs_mean.clone(), cfg.obs_std.clone())))
        .map_err(|e| e.to_string())?;
    let ids: Vec<&str> = seqs.tokens.keys().map(String::as_str).collect();
    let table = HashMap::new();
    let mut out: HashMap<String, Vec<Vec<f32>>> = HashMap::new();
    for a in 0..cfg.axes.len() {
        let curves = r.model.curves(&seqs, &ids, &CondKey::Axis(a), &table).map_err(|e| e.to_string())?;
        for (id, (g, _)) in ids.iter().zip(curves) {
            out.entry((*id).to_owned()).or_default().push(g);
        }
    }
    Ok(out)
}
