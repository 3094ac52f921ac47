//! Running a policy in a task (native, with the simulator): the controller that re-plans every
//! chunk (and picks up a new target at the next chunk boundary), seeded rollouts recorded as
//! project episodes, and the paper's metrics.
//!
//! Evaluation seeds come from their own stream ([`eval_seed`]), disjoint from the demo seeds; no
//! checkpoint is chosen on them (training keeps the final EMA weights), so they are held out.
//!
//! [`localization`] (where each axis puts its credit against the episode's events) and [`chance`]
//! (its chance levels, and the episodes held out of training) and [`periodic`] (the ripple every
//! episode's curve shares) need no simulator and build
//! everywhere, the web build included.

pub mod chance;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub mod experiment;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub mod iterate;
pub mod localization;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
mod metrics;
pub mod periodic;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
mod rollout;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
mod target;

#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub use metrics::{Metrics, metrics};
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub use rollout::{EvalSpec, PolicyController, RolloutOptions, eval_seed, evaluate, run_rollout, settle_steps};
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub use target::{peg_axis_of, recipe_target, task_target};
