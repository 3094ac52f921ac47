//! `fpl-core`: the GUI-free heart of the FPL Workbench.
//!
//! Data, axes (free-text axis vocabulary and the sentence encoder), simulation (MuJoCo, native
//! only), oracles, reward and policy learning, evaluation, and Rerun recording. The crate compiles
//! for `wasm32-unknown-unknown` with default features off; the native pieces sit behind the
//! `mujoco`, `rerun` and `encoder` features.

pub mod axes;
pub mod data;
#[cfg(all(feature = "import", not(target_arch = "wasm32")))]
pub mod dataset;
pub mod error;
pub mod eval;
mod matmul;
pub mod methods;
pub mod nn;
mod nnutil;
pub mod oracle;
pub mod paths;
pub mod policy;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod record;
pub mod reward;
pub mod rng;
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub mod sim;
mod wide;

pub use error::{Error, Result};

/// The crate version, as the `fpl version` command prints it.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
