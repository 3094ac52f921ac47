//! Algorithm 1 of the paper, with the simulated annotator: for each iteration, label new pairs
//! drawn from everything in the pool, retrain the reward model on all pairs, choose the policy
//! axes, train the FPL policy, roll it out at the automatic target and add the rollouts to the
//! pool. Every iteration's reward model (`models/<name>/`), policy (`policies/fpl-it<i>/`) and
//! rollouts (episodes `it<i>-rollout-*`, `iteration = i`, with their policy and targets) stay in
//! the project.

use serde::{Deserialize, Serialize};

use super::experiment::confirm_axes;
use super::{EvalSpec, Metrics, evaluate, metrics};
use crate::axes::TextEncoder;
use crate::data::{Project, Source};
use crate::oracle::{Oracle, OracleConfig, annotate};
use crate::policy::{self, PolicyOptions};
use crate::reward::{self, RewardOptions};
use crate::{Error, Result};

/// Settings of the loop.
#[derive(Clone, Debug)]
pub struct IterateOptions {
    pub iterations: usize,
    /// New pairs labelled per iteration.
    pub pairs: usize,
    /// Rollouts added to the pool per iteration.
    pub rollouts: usize,
    pub seed: u64,
    pub reward: RewardOptions,
    pub policy: PolicyOptions,
}

/// What one iteration produced.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub pairs_added: usize,
    pub pairs_total: usize,
    pub reward_model: String,
    pub policy_id: String,
    pub axes: Vec<String>,
    pub target: Vec<f32>,
    /// Of the iteration's rollouts.
    pub metrics: Metrics,
}

/// Runs the loop on `project`; `log` gets one line per step.
pub fn iterate(
    project: &mut Project,
    opts: &IterateOptions,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<IterationReport>> {
    if opts.iterations == 0 || opts.pairs == 0 {
        return Err(Error::Usage("the loop needs at least one iteration and one pair per iteration".into()));
    }
    if project.episodes().len() < 2 {
        return Err(Error::NothingToTrain(format!(
            "{} holds {} episodes; generate demos first (fpl demos)",
            project.root().display(),
            project.episodes().len()
        )));
    }
    let encoder = TextEncoder::load_default()?;
    let first = project.episodes().iter().filter_map(|m| m.iteration).max().unwrap_or(0) as usize + 1;
    let mut reports = Vec::new();
    for i in first..first + opts.iterations {
        let pool: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
        let mut oracle = Oracle::new(
            project.task(),
            OracleConfig { single: false, mistake_rate: 0.0, seed: opts.seed, marks: 0.0, descriptive: false },
        );
        let added = annotate(project, &pool, &mut oracle, opts.pairs, opts.seed.wrapping_mul(1000) + i as u64)?;
        let total = crate::data::PreferenceStore::open(&project.prefs_path())?.active_pairs().len();
        log(&format!("iteration {i}: {added} new pairs from a pool of {} episodes ({total} in all)", pool.len()));
        let cache = confirm_axes(project, &encoder)?;
        let ropts = RewardOptions { name: Some(format!("reward-it{i}")), ..opts.reward.clone() };
        let trained = reward::train_project(project, &ropts, cache.map(), &mut |_| {})?;
        log(&format!("iteration {i}: reward model {} on axes {}", trained.name, trained.stats.axes.join(", ")));
        let recipe = crate::methods::fpl_recipe(project)?;
        let target = super::recipe_target(&recipe, project.task(), crate::methods::Ask::Best)?;
        let popts = PolicyOptions { id: Some(format!("fpl-it{i}")), ..opts.policy.clone() };
        let pol = policy::train_on(project, &recipe, &popts, &mut |_| true)?;
        log(&format!("iteration {i}: policy {} trained on {} episodes", pol.id, recipe.episodes.len()));
        let prefix = format!("it{i}-rollout");
        let spec = EvalSpec {
            kind: project.task(),
            episodes: opts.rollouts,
            target: &target,
            seed_base: 200_000 + opts.seed.wrapping_mul(1000) + i as u64,
            prefix: &prefix,
        };
        let mut rollouts = evaluate(&pol.policy, &pol.id, &spec, &mut |_, _| {})?;
        for r in &mut rollouts {
            r.meta.source = Source::Rollout;
            r.meta.iteration = Some(i as u32);
        }
        let m = metrics(&rollouts.iter().map(|e| e.meta.clone()).collect::<Vec<_>>());
        project.add_episodes(&rollouts)?;
        log(&format!(
            "iteration {i}: {} rollouts at {} added: success {:.2}, throughput {:.2}",
            rollouts.len(),
            target.describe(&recipe.axes),
            m.success,
            m.throughput
        ));
        reports.push(IterationReport {
            iteration: i,
            pairs_added: added,
            pairs_total: total,
            reward_model: trained.name,
            policy_id: pol.id,
            axes: recipe.axes.clone(),
            target: target.values,
            metrics: m,
        });
    }
    Ok(reports)
}
