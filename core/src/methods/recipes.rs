//! The recipes of the policy methods: which episodes a method trains on and how each is
//! conditioned ([`Recipe`], what `policy::train_on` takes).

use crate::data::{Episode, Project, Source};
use crate::policy::{EpisodeCond, MAX_SIGMA, Recipe};
use crate::{Error, Result};

use super::Method;

/// Loads every episode of the project.
pub fn load_all(project: &Project) -> Result<Vec<Episode>> {
    project.episodes().iter().map(|m| project.load_episode(&m.id)).collect()
}

/// The FPL recipe: every episode, conditioned on the current reward model's standardised scores
/// (clipped to +/-[`MAX_SIGMA`]).
pub fn fpl_recipe(project: &Project) -> Result<Recipe> {
    let reward = crate::reward::load(project, None)?;
    let episodes = load_all(project)?;
    let cond = episodes
        .iter()
        .map(|e| {
            let z = reward.standardized(&e.meta.id).ok_or_else(|| {
                Error::Invalid(format!(
                    "episode {} has no score from reward model '{}' (retrain it: fpl reward train)",
                    e.meta.id, reward.name
                ))
            })?;
            let z = z.into_iter().map(|v| v.clamp(-MAX_SIGMA, MAX_SIGMA)).collect();
            Ok(EpisodeCond { per_step: vec![z], weight: 1.0 })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Recipe { method: Method::Fpl, episodes, cond, axes: reward.stats.axes.clone(), reward_model: Some(reward.name) })
}

/// Plain behaviour cloning on the demos (an imported dataset's episodes are its demos),
/// unconditioned.
pub fn bc_recipe(project: &Project) -> Result<Recipe> {
    let episodes: Vec<Episode> =
        load_all(project)?.into_iter().filter(|e| matches!(e.meta.source, Source::Demo | Source::Imported)).collect();
    let cond = episodes.iter().map(|_| EpisodeCond { per_step: vec![Vec::new()], weight: 1.0 }).collect();
    Ok(Recipe { method: Method::Bc, episodes, cond, axes: Vec::new(), reward_model: None })
}

/// FPL with a perfect reward model: every episode conditioned on the simulated annotator's true
/// axis values, standardised over the project. An upper bound for FPL, and what the benchmark
/// trains (it needs no reward model).
pub fn oracle_recipe(project: &Project) -> Result<Recipe> {
    if crate::oracle::task_axes(project.task()).is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no oracle knows the true axis values of {} episodes (train with --method fpl or bc)",
            project.root().display(),
            project.task()
        )));
    }
    let episodes = load_all(project)?;
    let axes: Vec<String> = crate::oracle::task_axes(project.task()).iter().map(|a| a.name.to_owned()).collect();
    let values: Vec<Vec<f64>> = episodes.iter().map(|e| crate::oracle::axis_values(&e.meta)).collect();
    let k = axes.len();
    let n = values.len().max(1) as f64;
    let mean: Vec<f64> = (0..k).map(|a| values.iter().map(|v| v[a]).sum::<f64>() / n).collect();
    let sd: Vec<f64> =
        (0..k).map(|a| (values.iter().map(|v| (v[a] - mean[a]).powi(2)).sum::<f64>() / n).sqrt().max(1e-6)).collect();
    let cond = values
        .iter()
        .map(|v| {
            let z = (0..k).map(|a| (((v[a] - mean[a]) / sd[a]) as f32).clamp(-MAX_SIGMA, MAX_SIGMA)).collect();
            EpisodeCond { per_step: vec![z], weight: 1.0 }
        })
        .collect();
    Ok(Recipe { method: Method::Oracle, episodes, cond, axes, reward_model: None })
}

/// Filtered BC: the demos plus every rollout that reached the task's success, unconditioned.
pub fn filtered_bc_recipe(project: &Project) -> Result<Recipe> {
    let episodes: Vec<Episode> = load_all(project)?
        .into_iter()
        .filter(|e| {
            matches!(e.meta.source, Source::Demo | Source::Imported)
                || (e.meta.source == Source::Rollout && e.meta.success)
        })
        .collect();
    let cond = episodes.iter().map(|_| EpisodeCond { per_step: vec![Vec::new()], weight: 1.0 }).collect();
    Ok(Recipe { method: Method::FilteredBc, episodes, cond, axes: Vec::new(), reward_model: None })
}
