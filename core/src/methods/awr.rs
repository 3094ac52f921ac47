//! Weighted Regression (AWR on the mean axis score; paper appendix "Baselines", Eq. 5): an
//! unconditioned policy whose loss weights each episode's samples by
//! `exp(BETA * clip(mean_k z_k, -AWR_CLIP, AWR_CLIP))`, with z the reward model's standardised
//! scores on the policy axes. The reference leaves the weight unclipped because its scores lie in
//! [-1, 1]; ours are in sigma units (up to +/-5), so the mean is clipped to +/-2, which bounds
//! the weights to [0.14, 7.4]. Weights are normalised to mean 1 over the episodes.

use crate::data::Project;
use crate::policy::{EpisodeCond, Recipe};
use crate::{Error, Result};

/// Temperature of the weights (the reference's beta = 1).
pub const BETA: f32 = 1.0;
/// Clip of the mean standardised score before exponentiation.
pub const AWR_CLIP: f32 = 2.0;

/// The weight of an episode with standardised scores `z` (before normalisation).
pub fn weight(z: &[f32]) -> f32 {
    let mean = z.iter().sum::<f32>() / z.len().max(1) as f32;
    (BETA * mean.clamp(-AWR_CLIP, AWR_CLIP)).exp()
}

/// Every episode of the project, unconditioned, weighted by its scores under the current
/// reward model.
pub fn recipe(project: &Project) -> Result<Recipe> {
    let reward = crate::reward::load(project, None)?;
    let episodes = crate::methods::load_all(project)?;
    let mut weights = episodes
        .iter()
        .map(|e| {
            reward.standardized(&e.meta.id).map(|z| weight(&z)).ok_or_else(|| {
                Error::model(format!("reward model '{}'", reward.name), format!("no score for episode {}", e.meta.id))
            })
        })
        .collect::<Result<Vec<f32>>>()?;
    let mean = weights.iter().sum::<f32>() / weights.len().max(1) as f32;
    for w in &mut weights {
        *w /= mean.max(1e-12);
    }
    let cond = weights.into_iter().map(|weight| EpisodeCond { per_step: vec![Vec::new()], weight }).collect();
    Ok(Recipe {
        method: super::Method::WeightedRegression,
        episodes,
        cond,
        axes: Vec::new(),
        reward_model: Some(reward.name),
    })
}
