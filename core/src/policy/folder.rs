//! The policy folder in a project: `policies/<id>/` with `config.json`, `model.safetensors` (the
//! EMA weights) and `training.json` (settings, data summary, loss history).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::model::{FlowPolicy, PolicyConfig};
use crate::data::{read_json, write_json};
use crate::{Error, Result};

/// `training.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyTraining {
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
    pub cond_noise: f32,
    /// The network (`mlp` or `transformer`; its sizes are in config.json).
    #[serde(default)]
    pub net: String,
    /// The per-task settings file the options started from (`core/src/methods/task_settings/`),
    /// None where the caller built them otherwise.
    #[serde(default)]
    pub settings: Option<String>,
    pub n_episodes: usize,
    pub n_samples: usize,
    /// (step, mean loss).
    pub losses: Vec<(usize, f32)>,
    pub stopped: Option<String>,
    pub seconds: f64,
    pub trained_unix_ms: u64,
}

/// Where policies live in a project.
pub fn policies_dir(project: &Path) -> PathBuf {
    project.join("policies")
}

/// The folder of policy `id`.
pub fn policy_dir(project: &Path, id: &str) -> PathBuf {
    policies_dir(project).join(id)
}

/// Ids of the project's saved policies, sorted.
pub fn list(project: &Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_dir(policies_dir(project))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join("config.json").is_file())
        .filter_map(|e| e.file_name().to_str().map(str::to_owned))
        .collect();
    ids.sort();
    ids
}

/// Saves a trained policy as `policies/<id>/`.
pub fn save(project: &Path, id: &str, policy: &FlowPolicy, training: &PolicyTraining) -> Result<PathBuf> {
    crate::data::check_id("policy id", id)?;
    let dir = policy_dir(project, id);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    write_json(&dir.join("config.json"), &policy.config)?;
    policy.save_weights(&dir.join("model.safetensors"))?;
    write_json(&dir.join("training.json"), training)?;
    Ok(dir)
}

/// Loads policy `id` of the project; the error lists the policies that exist.
pub fn load(project: &Path, id: &str) -> Result<FlowPolicy> {
    crate::data::check_id("policy id", id)?;
    let dir = policy_dir(project, id);
    if !dir.join("config.json").is_file() {
        let known = list(project);
        return Err(Error::Invalid(format!(
            "{}: no policy '{id}' (policies here: {})",
            project.display(),
            if known.is_empty() { "none; train one with fpl policy train".to_owned() } else { known.join(", ") }
        )));
    }
    let config: PolicyConfig = read_json(&dir.join("config.json"), "policy configuration")?;
    FlowPolicy::load(config, &dir.join("model.safetensors"))
}
