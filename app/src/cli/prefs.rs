//! `fpl prefs export|import`: preferences to and from the FPL reference layout, CSV and JSONL
//! (`fpl_core::data::export_prefs` and `import_prefs`; this prints their reports).

use std::path::Path;

use fpl_core::data::{PrefsFormat, Project, export_prefs, import_prefs};

/// Exports the project's active pairs as `fpl` (folder per pair) or `csv`.
pub fn export(project_dir: &Path, format: PrefsFormat, out: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    Ok(format!("{}\n", export_prefs(&project, format, out)?))
}

/// Merges pairs from an FPL-layout folder or a JSONL store file into the project's store,
/// skipping judgements it already holds and refusing pairs that name unknown episodes.
pub fn import(project_dir: &Path, from: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    Ok(format!("{}\n", import_prefs(&project, from)?))
}
