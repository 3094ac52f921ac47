//! `fpl import`: the dataset is read in a child process of this same binary
//! ([`crate::import_child`]), so a crash of a file library is an error that names the file.

use std::path::Path;

use fpl_core::dataset::{Format, ImportOptions};

use crate::import_child::{CHILD, import_here, in_child};

/// Imports `source` into `project`: in the child, the import itself; in the parent, the child
/// with a progress bar, its summary or its error passed on.
pub fn run(format: Format, source: &Path, project: &Path, options: &ImportOptions) -> anyhow::Result<String> {
    if std::env::var_os(CHILD).is_some() {
        return import_here(format, source, project, options);
    }
    let exe = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot find this program to read {}: {e}", source.display()))?;
    let bar = super::progress_bar(0, "import");
    let never = std::sync::atomic::AtomicBool::new(false);
    let out = in_child(&exe, format, source, project, options, &never, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    out
}
