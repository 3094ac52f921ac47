//! `fpl import`, with the dataset read in a child process of this same binary: the C libraries
//! that parse the files (libhdf5, FFmpeg) can crash on a damaged or hostile file (a robomimic file
//! whose global heap is corrupt makes libhdf5 1.10 read out of bounds: SIGSEGV), and a crash must
//! be an error that names the file, with nothing written, not the end of the command.

use std::path::Path;

use fpl_core::dataset::{Format, ImportOptions};

/// Set in the child: it imports itself.
const CHILD: &str = "FPL_IMPORT_CHILD";

/// Imports `source` into `project` (the child does the work and prints its summary; its error is
/// passed on as it is); a child killed by a signal is reported with the file and the signal.
pub fn run(format: Format, source: &Path, project: &Path, options: &ImportOptions) -> anyhow::Result<String> {
    if std::env::var_os(CHILD).is_some() {
        return Ok(format!("{}\n", fpl_core::dataset::import(format, source, project, options)?));
    }
    let exe = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot find this program to read {}: {e}", source.display()))?;
    let child = std::process::Command::new(exe)
        .args(std::env::args_os().skip(1))
        .env(CHILD, "1")
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the reader of {}: {e}", source.display()))?;
    let pid = child.id();
    let out = child.wait_with_output()?;
    if out.status.success() {
        return Ok(String::new());
    }
    if let Some(code) = out.status.code() {
        // The child said what was wrong (on stderr) and wrote nothing.
        std::process::exit(code);
    }
    remove_staging(project, pid);
    let signal = std::os::unix::process::ExitStatusExt::signal(&out.status).unwrap_or(0);
    anyhow::bail!(
        "{}: reading it crashed the file library (signal {signal}): the file is damaged or not a {} dataset; \
         nothing was imported",
        source.display(),
        format.name()
    )
}

/// The staging folder a killed child left beside `project` (`fpl_core::dataset::import` names it
/// `.NAME.importing-PID`).
fn remove_staging(project: &Path, pid: u32) {
    let (Some(parent), Some(name)) = (project.parent(), project.file_name()) else { return };
    let parent = if parent.as_os_str().is_empty() { Path::new(".") } else { parent };
    let staging = parent.join(format!(".{}.importing-{pid}", name.to_string_lossy()));
    let _ = std::fs::remove_dir_all(staging);
}
