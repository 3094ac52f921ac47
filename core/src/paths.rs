//! Where the assets installed by `scripts/setup.sh` and shipped in `assets/` live.
//!
//! `FPL_CACHE_DIR` and `FPL_ASSETS_DIR` override the defaults, which are the workspace's
//! `.cache/` and `assets/` folders as seen at build time.

use std::path::PathBuf;

/// The cache folder holding `mujoco/` and `minilm/` (see `scripts/setup.sh`).
pub fn cache_dir() -> PathBuf {
    std::env::var_os("FPL_CACHE_DIR").map_or_else(|| workspace_root().join(".cache"), PathBuf::from)
}

/// The `assets/` folder with MJCF scenes and default settings.
pub fn assets_dir() -> PathBuf {
    std::env::var_os("FPL_ASSETS_DIR").map_or_else(|| workspace_root().join("assets"), PathBuf::from)
}

/// The folder with the all-MiniLM-L6-v2 files (`config.json`, `tokenizer.json`, `model.safetensors`).
pub fn minilm_dir() -> PathBuf {
    cache_dir().join("minilm")
}

fn workspace_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map_or(manifest.clone(), PathBuf::from)
}
