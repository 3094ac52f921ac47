//! A dataset import in a child process of this same binary (`fpl import`, and the Data view's
//! "Import dataset..."): the C libraries that parse the files (libhdf5, FFmpeg) can crash on a
//! damaged or hostile file (a robomimic file whose global heap is corrupt makes libhdf5 1.10 read
//! out of bounds: SIGSEGV; another corruption of that heap makes it loop for ever), and a crash
//! or a hang must be an error that names the file, with nothing written, not the end (or the
//! stall) of the command or of the window.

use std::io::{BufRead as _, Read as _};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use fpl_core::dataset::{Format, ImportOptions};

/// Set in the child: it imports itself.
pub const CHILD: &str = "FPL_IMPORT_CHILD";

/// The child's progress lines on stdout: `fpl-import-progress DONE TOTAL`.
const PROGRESS: &str = "fpl-import-progress ";

/// How often the parent looks at `cancel` while the child is silent.
const LOOK: Duration = Duration::from_millis(100);

/// A child silent this long (no progress line: an episode read takes milliseconds) is stopped.
pub const STALL: Duration = Duration::from_secs(30);

/// The child's side: the import itself, its progress on stdout; returns the summary to print.
pub fn import_here(format: Format, source: &Path, project: &Path, options: &ImportOptions) -> anyhow::Result<String> {
    // This process only reads the dataset: libhdf5 may take no more memory than the file's
    // checked sizes promise.
    fpl_core::dataset::ceiling::enable();
    #[allow(clippy::print_stdout, reason = "the parent reads the child's progress on its stdout")]
    let progress = |done, total| println!("{PROGRESS}{done} {total}");
    let report = fpl_core::dataset::import_with_progress(format, source, project, options, &progress)?;
    Ok(format!("{report}\n"))
}

/// Imports `source` into `project` in a child process of `exe` (this program, `fpl`), calling
/// `progress(done, total)` as it reads episodes. Returns the child's summary; a refused dataset
/// gives the child's own error (what `fpl import` prints), a child killed by a signal an error
/// with the file and the signal, and `cancel` set while it runs stops the child (an error that
/// says so). Either way nothing is left at `project`.
pub fn in_child(
    exe: &Path,
    format: Format,
    source: &Path,
    project: &Path,
    options: &ImportOptions,
    cancel: &AtomicBool,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<String> {
    let mut cmd = Command::new(exe);
    // `--project=P` and the dataset after `--`: paths that start with '-' stay paths.
    let mut project_arg = std::ffi::OsString::from("--project=");
    project_arg.push(project);
    cmd.arg("import").arg("--from").arg(format.name()).arg(project_arg);
    if let Some(keys) = &options.obs_keys {
        cmd.arg("--obs-keys").arg(keys.join(","));
    }
    for camera in options.cameras.iter().flatten() {
        cmd.arg(format!("--camera={camera}"));
    }
    cmd.arg("--").arg(source);
    let mut child = cmd
        .env(CHILD, "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the reader of {}: {e}", source.display()))?;
    let pid = child.id();
    // stderr on its own thread: a child that writes much there must not block on a full pipe.
    let stderr = child.stderr.take().and_then(|mut e| {
        std::thread::Builder::new()
            .name("fpl-import-stderr".into())
            .spawn(move || {
                let mut text = String::new();
                let _ = e.read_to_string(&mut text);
                text
            })
            .ok()
    });
    // stdout on its own thread too, so that a silent child can be stopped.
    let (tx, lines) = std::sync::mpsc::channel();
    if let Some(out) = child.stdout.take() {
        std::thread::Builder::new().name("fpl-import-stdout".into()).spawn(move || {
            for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        })?;
    }
    let mut summary = String::new();
    let mut heard = Instant::now();
    loop {
        if cancel.load(Ordering::Relaxed) {
            let _ = child.kill();
            let _ = child.wait();
            remove_staging(project, pid);
            if project.join(fpl_core::data::PROJECT_FILE).is_file() {
                // The child had moved the finished project into place: the import is done.
                return Ok(format!("{summary}imported into {} before the cancel\n", project.display()));
            }
            anyhow::bail!("the import of {} was cancelled; nothing was imported", source.display());
        }
        match lines.recv_timeout(LOOK) {
            Ok(line) => {
                heard = Instant::now();
                match line.strip_prefix(PROGRESS).and_then(|r| r.split_once(' ')) {
                    Some((d, t)) => progress(d.parse().unwrap_or(0), t.parse().unwrap_or(0)),
                    None => summary += &format!("{line}\n"),
                }
            }
            Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) if heard.elapsed() < STALL => {}
            Err(RecvTimeoutError::Timeout) => {
                let _ = child.kill();
                let _ = child.wait();
                remove_staging(project, pid);
                anyhow::bail!(
                    "{}: reading it made no progress for {} s (the file library hung on it): the file is damaged \
                     or not a {} dataset; nothing was imported",
                    source.display(),
                    STALL.as_secs(),
                    format.name()
                );
            }
        }
    }
    let status = child.wait()?;
    let stderr = stderr.and_then(|t| t.join().ok()).unwrap_or_default();
    if status.success() {
        return Ok(summary);
    }
    if status.code().is_some() {
        // The child said what was wrong and wrote nothing: its message, from its "error: " line on.
        let message = stderr.find("error: ").map_or(stderr.trim(), |i| stderr[i + 7..].trim());
        anyhow::bail!("{message}");
    }
    remove_staging(project, pid);
    let signal = std::os::unix::process::ExitStatusExt::signal(&status).unwrap_or(0);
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
