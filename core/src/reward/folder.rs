//! The model folder in a project: `models/<name>/` with `config.json`, `model.safetensors`,
//! `stats.json` (mu, sigma, axes, training-data hash, validation accuracy) and the scores of the
//! project's episodes (`scores.json`, per-step curves in `curves.safetensors`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::data::{CondKey, Sequences, TextTable};
use super::model::{RewardConfig, RewardModel};
use super::net::Conditioning;
use crate::axes::{PolicyAxes, normalize};
use crate::data::{Project, read_json, write_atomic, write_json};
use crate::{Error, Result};

/// `stats.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardStats {
    pub axes: Vec<String>,
    /// Mean and standard deviation of r(tau | l) over the project's episodes, per axis.
    pub mu: Vec<f32>,
    pub sigma: Vec<f32>,
    pub data_hash: String,
    pub mode: String,
    pub best_epoch: usize,
    pub val_acc: Vec<Option<f32>>,
    pub n_train_pairs: usize,
    pub n_val_pairs: usize,
    pub trained_unix_ms: u64,
    /// The training seed, which also drew the train/validation split (0 in models saved before
    /// it was recorded, the default seed).
    #[serde(default)]
    pub seed: u64,
    /// Whether Equal verdicts were trained on (false in models saved before it was recorded).
    #[serde(default)]
    pub ties: bool,
    /// Whether the saved weights were refitted on every pair for `best_epoch` epochs after the
    /// split run chose that count (`val_acc` is then the split run's; false in older models).
    #[serde(default)]
    pub refit: bool,
    /// Whether the split run kept its last epoch instead of its best (false in older models).
    #[serde(default)]
    pub keep_last: bool,
}

impl RewardStats {
    /// The labelled pairs the model was trained from: both halves of the split.
    pub fn n_pairs(&self) -> usize {
        self.n_train_pairs + self.n_val_pairs
    }

    /// What is wrong with these statistics for a model of `k` axes: one axis name, one finite
    /// mu and one finite, positive sigma per axis; None when nothing is.
    pub fn problem(&self, k: usize) -> Option<String> {
        if self.axes.len() != k || self.mu.len() != k || self.sigma.len() != k {
            return Some(format!(
                "{} axes, {} mu and {} sigma for a model of {k} axes",
                self.axes.len(),
                self.mu.len(),
                self.sigma.len()
            ));
        }
        if self.mu.iter().any(|v| !v.is_finite()) || self.sigma.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Some("mu must be finite and sigma finite and positive".into());
        }
        None
    }
}

/// Returns (raw) per episode and axis; standardised on request.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    pub returns: BTreeMap<String, Vec<f32>>,
}

/// Where reward models live in a project.
pub fn models_dir(project: &Path) -> PathBuf {
    project.join("models")
}

/// The folder of the model called `name`.
pub fn model_dir(project: &Path, name: &str) -> PathBuf {
    models_dir(project).join(name)
}

/// The name of the project's current reward model, if one was trained.
pub fn current_model(project: &Path) -> Option<String> {
    std::fs::read_to_string(models_dir(project).join("current_reward.txt"))
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
}

/// Per-step curves: episode id -> one curve per policy axis.
pub type Curves = BTreeMap<String, Vec<Vec<f32>>>;

/// Scores every episode on every policy axis: the returns, [mu, sigma] per axis, and the curves.
pub fn score_all(model: &RewardModel, seqs: &Sequences, text: &TextTable) -> Result<(Scores, Vec<Vec<f32>>, Curves)> {
    let ids: Vec<&str> = seqs.tokens.keys().map(String::as_str).collect();
    let k = model.config.axes.len();
    let mut returns: BTreeMap<String, Vec<f32>> = ids.iter().map(|id| ((*id).to_owned(), vec![0.0; k])).collect();
    let mut curves: Curves = ids.iter().map(|id| ((*id).to_owned(), vec![Vec::new(); k])).collect();
    let mut stats = vec![Vec::new(); 2];
    for a in 0..k {
        let cond = CondKey::Axis(a);
        let out = model.curves(seqs, &ids, &cond, text)?;
        let rs: Vec<f64> = out.iter().map(|(_, r)| f64::from(*r)).collect();
        let mu = rs.iter().sum::<f64>() / rs.len().max(1) as f64;
        let var = rs.iter().map(|r| (r - mu).powi(2)).sum::<f64>() / rs.len().max(1) as f64;
        stats[0].push(mu as f32);
        stats[1].push((var.sqrt() as f32).max(1e-6));
        for (id, (g, r)) in ids.iter().zip(out) {
            if let Some(v) = returns.get_mut(*id) {
                v[a] = r;
            }
            if let Some(c) = curves.get_mut(*id) {
                c[a] = g;
            }
        }
    }
    Ok((Scores { returns }, stats, curves))
}

/// Saves the model, its statistics and the project's scores under `models/<name>/` and makes it
/// the project's current reward model.
pub fn save(
    project: &Path,
    name: &str,
    model: &RewardModel,
    stats: &RewardStats,
    scores: &Scores,
    curves: &Curves,
) -> Result<PathBuf> {
    crate::data::check_id("reward model name", name)?;
    let dir = model_dir(project, name);
    // Nothing is written for a model whose scores are not finite (a diverged training).
    check_scores(&dir, model.config.axes.len(), stats, scores)?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    write_json(&dir.join("config.json"), &model.config)?;
    model.save(&dir.join("model.safetensors"))?;
    write_json(&dir.join("stats.json"), stats)?;
    write_json(&dir.join("scores.json"), scores)?;
    let mut tensors: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
    for (id, per_axis) in curves {
        let t = per_axis.first().map_or(0, Vec::len);
        let bytes: Vec<u8> = per_axis.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        tensors.push((id.clone(), bytes, vec![per_axis.len(), t]));
    }
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(id, b, shape)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), b).map(|v| (id.clone(), v))
        })
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| Error::encode("curves", e))?;
    let bytes = safetensors::serialize(views, None).map_err(|e| Error::encode("curves", e))?;
    write_atomic(&dir.join("curves.safetensors"), &bytes)?;
    write_atomic(&models_dir(project).join("current_reward.txt"), name.as_bytes())?;
    Ok(dir)
}

/// A loaded model folder.
pub struct LoadedReward {
    pub name: String,
    pub model: RewardModel,
    pub stats: RewardStats,
    pub scores: Scores,
}

impl LoadedReward {
    /// Standardised scores (r - mu) / sigma of an episode, per axis.
    pub fn standardized(&self, episode: &str) -> Option<Vec<f32>> {
        self.scores
            .returns
            .get(episode)
            .map(|r| r.iter().enumerate().map(|(i, v)| (v - self.stats.mu[i]) / self.stats.sigma[i]).collect())
    }
}

/// `stats.json` and `scores.json` against each other and the model's `k` axes: one finite mu
/// and positive sigma per axis, one finite score per axis and episode.
fn check_scores(dir: &Path, k: usize, stats: &RewardStats, scores: &Scores) -> Result<()> {
    if let Some(p) = stats.problem(k) {
        return Err(Error::bad_file(dir.join("stats.json"), p));
    }
    for (id, r) in &scores.returns {
        if r.len() != k {
            return Err(Error::bad_file(
                dir.join("scores.json"),
                format!("episode '{id}' has {} scores for {k} axes", r.len()),
            ));
        }
        if r.iter().any(|v| !v.is_finite()) {
            return Err(Error::bad_file(
                dir.join("scores.json"),
                format!("episode '{id}' has a score that is not finite"),
            ));
        }
    }
    Ok(())
}

/// Loads model `name` (or the current one) of the project and checks that it fits the project.
pub fn load(project: &Project, name: Option<&str>) -> Result<LoadedReward> {
    let name = match name {
        Some(n) => n.to_owned(),
        None => current_model(project.root())
            .ok_or_else(|| Error::NoRewardModel { project: project.root().to_path_buf() })?,
    };
    if let Some(p) = crate::data::id_problem(&name) {
        let from = if current_model(project.root()).as_deref() == Some(name.as_str()) {
            format!("{}: ", models_dir(project.root()).join("current_reward.txt").display())
        } else {
            String::new()
        };
        return Err(Error::Invalid(format!("{from}reward model name: {p}")));
    }
    let dir = model_dir(project.root(), &name);
    let config: RewardConfig = read_json(&dir.join("config.json"), "model configuration")?;
    let stats: RewardStats = read_json(&dir.join("stats.json"), "model statistics")?;
    let scores: Scores = read_json(&dir.join("scores.json"), "scores")?;
    check_scores(&dir, config.axes.len(), &stats, &scores)?;
    if let Some(ep) = project.episodes().first()
        && (ep.obs_dim != config.obs_mean.len() || config.net.obs_dim != super::data::token_width(ep.obs_dim))
    {
        return Err(Error::bad_file(
            dir.join("config.json"),
            format!(
                "the model reads {}-D observations but the project's episodes have {}",
                config.obs_mean.len(),
                ep.obs_dim
            ),
        ));
    }
    if let Some(l) = PolicyAxes::load(project.root())?
        && l.names() != config.axes.iter().map(String::as_str).collect::<Vec<_>>()
    {
        return Err(Error::bad_file(
            dir.join("config.json"),
            format!(
                "the model's axes [{}] are not the project's policy axes [{}]",
                config.axes.join(", "),
                l.names().join(", ")
            ),
        ));
    }
    let model = RewardModel::load(config, &dir.join("model.safetensors"))?;
    Ok(LoadedReward { name, model, stats, scores })
}

/// Reads the per-step curves of one episode: (axes x tokens).
pub fn load_curves(project: &Path, name: &str, episode: &str) -> Result<Vec<Vec<f32>>> {
    crate::data::check_id("reward model name", name)?;
    let path = model_dir(project, name).join("curves.safetensors");
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| Error::bad_file(&path, e.to_string()))?;
    let t = st.tensor(episode).map_err(|e| Error::bad_file(&path, format!("episode '{episode}': {e}")))?;
    super::curves::decode(&t, None).map_err(|e| Error::bad_file(&path, format!("episode '{episode}' {e}")))
}

/// The condition that scores `text` under `loaded`: a policy axis it names, else the free text
/// (text mode only; a heads-mode model takes a known phrasing of one of its axes).
pub fn cond_for(project: &Project, loaded: &LoadedReward, text: &str) -> Result<CondKey> {
    if let Some(i) = loaded.stats.axes.iter().position(|a| normalize(a) == normalize(text)) {
        return Ok(CondKey::Axis(i));
    }
    match loaded.model.config.net.conditioning {
        Conditioning::Text => Ok(CondKey::Text(normalize(text))),
        Conditioning::Heads => {
            let axes = PolicyAxes::load(project.root())?
                .ok_or_else(|| Error::NoPolicyAxes { project: project.root().to_path_buf() })?;
            axes.axis_of(text).map(CondKey::Axis).ok_or_else(|| {
                Error::model(
                    format!("reward model '{}'", loaded.name),
                    format!(
                        "a heads-mode model scores only its policy axes ({}); '{text}' is none of their phrasings",
                        loaded.stats.axes.join(", ")
                    ),
                )
            })
        }
    }
}

/// The project's embedding cache with every text a model needs ([`super::needed_texts`]) and
/// `extra` embedded, encoding (and saving) the missing ones with the default encoder.
#[cfg(feature = "encoder")]
pub fn embeddings(project: &Project, extra: &[&str]) -> Result<crate::axes::EmbeddingCache> {
    let mut cache = crate::axes::EmbeddingCache::load(project.root())?;
    let mut texts = super::needed_texts(project)?;
    texts.extend(extra.iter().map(|t| normalize(t)));
    let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
    if refs.iter().any(|t| cache.get(t).is_none()) {
        cache.ensure(&refs, &crate::axes::TextEncoder::load_default()?)?;
        cache.save()?;
    }
    Ok(cache)
}
