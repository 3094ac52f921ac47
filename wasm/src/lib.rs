//! `fpl-web`: the browser build of the FPL Workbench.
//!
//! It links `fpl-core` with default features off (no MuJoCo, no Rerun, no threads), which is what
//! proves the core stays portable; the web UI itself arrives with the web-build issue.

/// The version of the core library this build links.
pub fn core_version() -> &'static str {
    fpl_core::VERSION
}
