//! `fpl export-web`: the project as one bundle file for the web build (episodes with their
//! recorded poses, the scene, the preference store, the current model's scores and curves; with
//! `--frames`, the imported episodes' camera frames).

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::bundle::{BUNDLE_EXT, export_bundle};

/// Writes the bundle of `project` to `out` (default `<project>/<name>.fplweb`), with the
/// cameras' frames when `frames`; says where and how big.
pub fn run(project: &Path, out: Option<&Path>, frames: bool) -> anyhow::Result<String> {
    let bytes = export_bundle(project, frames)?;
    let out: PathBuf = out.map_or_else(
        || {
            let name = project.file_name().and_then(|n| n.to_str()).unwrap_or("project");
            project.join(format!("{name}.{BUNDLE_EXT}"))
        },
        Path::to_path_buf,
    );
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    fpl_core::data::write_atomic(&out, &bytes)?;
    Ok(format!(
        "wrote {} ({:.1} MB); open it in the web build (scripts/build_web.sh), then merge the downloaded \
         preferences with `fpl prefs import --project {} FILE`\n",
        out.display(),
        bytes.len() as f64 / 1e6,
        project.display()
    ))
}
