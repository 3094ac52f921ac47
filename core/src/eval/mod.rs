//! Running a policy in a task: the controller that re-plans every chunk (and picks up a new
//! target at the next chunk boundary), seeded rollouts recorded as project episodes, and the
//! paper's metrics.
//!
//! Evaluation seeds come from their own stream ([`eval_seed`]), disjoint from the demo seeds; no
//! checkpoint is chosen on them (training keeps the final EMA weights), so they are held out.

pub mod experiment;
pub mod iterate;
mod metrics;
mod rollout;

pub use metrics::{Metrics, metrics};
pub use rollout::{EvalSpec, PolicyController, RolloutOptions, eval_seed, evaluate, run_rollout, settle_steps};
