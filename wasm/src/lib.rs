//! `fpl-web`: the browser build of the FPL Workbench.
//!
//! On `wasm32-unknown-unknown` this is the workbench's web shell: it opens a project bundle
//! (`fpl export-web`), annotates pairs with the desktop's Annotate view (shared code from fpl-app,
//! built without its `native` feature), shows the Inspect view's reward curves from the bundle's
//! precomputed curves, keeps what the annotator entered in the browser's local storage, and hands
//! the preference file (store JSONL, for `fpl prefs import`) to the page for download. It links
//! `fpl-core` with default features off (no MuJoCo, no Rerun, no threads).

#[cfg(target_arch = "wasm32")]
mod web;

/// The version of the core library this build links.
pub fn core_version() -> &'static str {
    fpl_core::VERSION
}
