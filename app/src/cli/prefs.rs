//! `fpl prefs export|import`: preferences to and from the FPL reference layout, CSV, JSONL and
//! LeRobot's parquet (`fpl_core::data::export_prefs`, `import_prefs` and
//! `fpl_core::dataset::export::export_lerobot`; this prints their reports).

use std::path::Path;

use fpl_core::data::{PrefsFormat, Project, export_prefs, import_prefs};

/// Exports the project's active pairs as `fpl` (folder per pair) or `csv`; None: LeRobot's
/// parquet table, with the current reward model's scores where the project has one.
pub fn export(project_dir: &Path, format: Option<PrefsFormat>, out: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    if let Some(f) = format {
        return Ok(format!("{}\n", export_prefs(&project, f, out)?));
    }
    let reward = match fpl_core::reward::current_model(project.root()) {
        Some(_) => Some(fpl_core::reward::load(&project, None)?),
        None => None,
    };
    let done = fpl_core::dataset::export::export_lerobot(&project, reward.as_ref(), out)?;
    Ok(format!("wrote {done} to {}\n", out.display()))
}

/// Merges pairs from an FPL-layout folder or a JSONL store file into the project's store,
/// skipping judgements it already holds and refusing pairs that name unknown episodes.
pub fn import(project_dir: &Path, from: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    Ok(format!("{}\n", import_prefs(&project, from)?))
}
