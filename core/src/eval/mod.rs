//! Running a policy in a task: the controller that re-plans every chunk (and picks up a new
//! target at the next chunk boundary), seeded rollouts recorded as project episodes, and the
//! paper's metrics.
//!
//! Evaluation seeds come from their own stream ([`eval_seed`]), disjoint from the demo seeds; no
//! checkpoint is chosen on them (training keeps the final EMA weights), so they are held out.

pub mod experiment;
pub mod iterate;
pub mod localization;
mod metrics;
mod rollout;

pub use metrics::{Metrics, metrics};
pub use rollout::{EvalSpec, PolicyController, RolloutOptions, eval_seed, evaluate, run_rollout, settle_steps};

use crate::Result;
use crate::data::TaskKind;
use crate::policy::{FlowPolicy, Target};

/// A checkpoint scorer for `policy::train_scored`: `episodes` rollouts at `target` on the seeds
/// `eval_seed(seed_base, i)`, scored by the task's success (rearrangement: strict success).
pub fn selection_scorer(
    kind: TaskKind,
    episodes: usize,
    target: &Target,
    seed_base: u64,
) -> impl FnMut(&FlowPolicy) -> Result<f64> + '_ {
    move |p: &FlowPolicy| {
        let spec = EvalSpec { kind, episodes, target, seed_base, prefix: "select" };
        let eps = evaluate(p, "select", &spec, &mut |_, _| {})?;
        let m = metrics(&eps.iter().map(|e| e.meta.clone()).collect::<Vec<_>>());
        Ok(if kind == TaskKind::ObjectRearrangement { m.strict } else { m.success })
    }
}
