//! The workbench's own benchmarks (`fpl bench gui`, and the Inspect and Steer frame costs), run
//! head-less by the command line; the simulator, policy, encoder, reward and server benches are
//! commands in `cli/`.

pub mod gui;
pub mod inspect;
pub mod steer;
