//! Hostile datasets against `fpl import`: mutated robomimic files (bytes of an h5py-written file)
//! and LeRobot datasets (info.json by its values, the parquet files and the mp4 by their bytes)
//! are imported or refused with an error, never a crash, a hang or a half-written project; an
//! imported project's mutated dataset.json is an error or opens, and its frames read or fail with
//! an error. 2 000 cases per target here, `scripts/fuzz.sh` runs 100 000.
//!
//! Each case is read and checked by a worker: this test binary started again, which runs
//! `fpl_core::dataset::check` (the reading and checking of `fpl import`, nothing written) case
//! after case in one process. Where the worker dies on a case (libhdf5 or FFmpeg crashing on it),
//! the case goes through the real `fpl import` binary, whose reading runs in a child process: it
//! must refuse it with an error. Every 50th case goes through the binary too, which must give the
//! worker's verdict and leave no half-written project.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::io::{BufRead as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::Duration;

use fpl_tests::fuzz;

const CI_CASES: usize = 2000;
/// Set in the worker's environment.
const WORKER: &str = "FPL_IMPORT_WORKER";
/// Cases between two that go through the `fpl import` binary as well.
const THROUGH_THE_BINARY: usize = 50;

/// The worker of the fuzz targets: with [`WORKER`] set (this binary started by [`Worker`]), reads
/// `FORMAT PATH` lines and answers each `fpl-case ok`, `fpl-case refused` or `fpl-case panic`
/// after `fpl_core::dataset::check`. Run as a plain test, it checks one good dataset and stops.
#[test]
fn import_worker() {
    if std::env::var_os(WORKER).is_none() {
        let source = common::dataset_fixtures().join("lerobot_v30");
        let options = fpl_core::dataset::ImportOptions::default();
        assert_eq!(fpl_core::dataset::check(fpl_core::dataset::Format::Lerobot, &source, &options).unwrap(), 3);
        return;
    }
    // A case that runs 10 s (a library loop) ends the worker: were its parent gone (the fuzz
    // watchdog ends the test process at once), it would spin for ever. Abort, not exit: exit
    // would run libhdf5's exit handler, which waits for the lock the looping read holds.
    let started = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let now_ms =
        || std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
    let watched = std::sync::Arc::clone(&started);
    std::thread::Builder::new()
        .name("fuzz-worker-watchdog".into())
        .spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(100));
                let t = watched.load(std::sync::atomic::Ordering::Relaxed);
                if t != 0 && now_ms().saturating_sub(t) > 10_000 {
                    std::process::abort();
                }
            }
        })
        .unwrap();
    // As in `fpl import`'s reader child: libhdf5's memory under a ceiling.
    fpl_core::dataset::ceiling::enable();
    let mut out = std::io::stdout().lock();
    for line in std::io::stdin().lock().lines() {
        started.store(now_ms(), std::sync::atomic::Ordering::Relaxed);
        let line = line.unwrap();
        let (format, path) = line.split_once(' ').unwrap();
        let format = if format == "robomimic" {
            fpl_core::dataset::Format::Robomimic
        } else {
            fpl_core::dataset::Format::Lerobot
        };
        let options = fpl_core::dataset::ImportOptions::default();
        let verdict = match std::panic::catch_unwind(|| fpl_core::dataset::check(format, Path::new(path), &options)) {
            Ok(Ok(_)) => "ok",
            Ok(Err(_)) => "refused",
            Err(_) => "panic",
        };
        started.store(0, std::sync::atomic::Ordering::Relaxed);
        writeln!(out, "fpl-case {verdict}").unwrap();
        out.flush().unwrap();
    }
}

/// How long the worker may take over a case before it counts as dead on it (its cases take
/// milliseconds; one slowed by a busy machine only costs a trip through the binary).
const WORKER_LIMIT: Duration = Duration::from_secs(1);
/// How long a case may take: a hanging read is refused by `fpl import` after its stall limit.
const CASE_LIMIT: Duration = Duration::from_secs(fpl_app::import_child::STALL.as_secs() + 15);

/// This test binary running [`import_worker`] with [`WORKER`] set.
struct Worker {
    child: Child,
    stdin: ChildStdin,
    /// The worker's stdout lines, read on their own thread.
    lines: Receiver<String>,
    cases: usize,
    /// Cases the worker died on or hung on (each refused by `fpl import`).
    deaths: usize,
}

impl Worker {
    fn start() -> Self {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["import_worker", "--exact", "--nocapture", "--test-threads", "1"])
            .env(WORKER, "1")
            .env("RUST_BACKTRACE", "0")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let stdout = std::io::BufReader::new(child.stdout.take().unwrap());
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("fuzz-import-worker".into())
            .spawn(move || {
                for line in stdout.lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })
            .unwrap();
        Self { child, stdin, lines, cases: 0, deaths: 0 }
    }

    /// The worker's verdict on `source` (true: it would import); Err(true) when the worker died
    /// on it, Err(false) when it did not answer within [`WORKER_LIMIT`].
    fn check(&mut self, format: &str, source: &Path) -> Result<bool, bool> {
        writeln!(self.stdin, "{format} {}", source.display()).map_err(|_| true)?;
        loop {
            let line = match self.lines.recv_timeout(WORKER_LIMIT) {
                Ok(line) => line,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Err(true),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => return Err(false),
            };
            // The first answer follows libtest's "test import_worker ... " on its line.
            if let Some((_, v)) = line.trim().split_once("fpl-case ") {
                assert_ne!(v, "panic", "reading {} panicked", source.display());
                return Ok(v == "ok");
            }
        }
    }

    /// The case through the worker, and through the binary where the worker died or every
    /// [`THROUGH_THE_BINARY`]th case (which must agree); true when imported.
    fn case(&mut self, format: &str, source: &Path, project: &Path) -> bool {
        self.cases += 1;
        match self.check(format, source) {
            Ok(v) if !self.cases.is_multiple_of(THROUGH_THE_BINARY) => v,
            Ok(v) => {
                assert_eq!(import(format, source, project), v, "fpl import and the worker disagree on a case");
                v
            }
            Err(died) => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let (cases, deaths) = (self.cases, self.deaths + usize::from(died));
                *self = Self::start();
                (self.cases, self.deaths) = (cases, deaths);
                // A slow case is the binary's to judge; one the worker died on it must refuse.
                let imported = import(format, source, project);
                assert!(!(died && imported), "the worker died on a case that fpl import imports");
                imported
            }
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `fpl import` of `source` into `project`: true when imported; an error must name the file and
/// leave neither the project nor a staging folder; anything but exit 0 or 1 is a crash (panics).
fn import(format: &str, source: &Path, project: &Path) -> bool {
    let out = Command::new(env!("CARGO_BIN_EXE_fpl"))
        .args(["import", "--from", format])
        .arg(source)
        .arg("--project")
        .arg(project)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {
            std::fs::remove_dir_all(project).unwrap();
            true
        }
        Some(1) => {
            assert!(!project.exists(), "a refused import left {}: {err}", project.display());
            let parent = project.parent().unwrap();
            let staging = std::fs::read_dir(parent)
                .unwrap()
                .flatten()
                .any(|e| e.file_name().to_string_lossy().contains(".importing-"));
            assert!(!staging, "a refused import left a staging folder: {err}");
            assert!(err.contains("error"), "{err}");
            false
        }
        other => panic!("fpl import ended with {other:?} (a crash): {err}"),
    }
}

/// `fpl import --from robomimic FILE --project PROJECT`.
fn import_robomimic(file: &Path, project: &Path) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fpl"));
    cmd.args(["import", "--from", "robomimic"]).arg(file).arg("--project").arg(project);
    cmd.output().unwrap()
}

/// `fpl import` of the hostile fixture `name` (tests/fixtures/hostile/): it must exit 1 with an
/// error naming the file and containing `says`, and leave nothing beside the project.
fn refused_hostile(name: &str, says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/hostile").join(name);
    let project = dir.path().join("p");
    let t = std::time::Instant::now();
    let out = import_robomimic(&file, &project);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(name) && err.contains(says), "{err}");
    assert!(t.elapsed() < CASE_LIMIT, "took {:?}", t.elapsed());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing is left beside the project");
}

/// The file libhdf5 1.10 loops on for ever (in `H5HG_read`, reading the `env_args` string of
/// another corrupt global heap; found by the 100 000-case run of the robomimic target): `fpl
/// import` stops its reader after its stall limit and refuses the file, nothing written.
#[test]
fn a_file_that_hangs_libhdf5_is_refused_after_the_stall_limit_and_nothing_is_written() {
    refused_hostile("robomimic_heap_loop.hdf5", "made no progress");
}

/// A real robomimic file (h5py-written: 16 demos, two cameras) imports through `fpl import`,
/// whose reader runs libhdf5 under the memory ceiling, into the same files as an import in this
/// process, where no ceiling is set.
#[test]
fn a_real_robomimic_file_imports_the_same_under_the_memory_ceiling() {
    let dir = tempfile::tempdir().unwrap();
    let file = common::dataset_fixtures().join("robomimic.hdf5");
    let (cli, here) = (dir.path().join("cli/p"), dir.path().join("here/p"));
    let out = import_robomimic(&file, &cli);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let options = fpl_core::dataset::ImportOptions::default();
    fpl_core::dataset::import(fpl_core::dataset::Format::Robomimic, &file, &here, &options).unwrap();
    let relative = |root: &Path| -> Vec<PathBuf> {
        files_of(root).iter().map(|f| f.strip_prefix(root).unwrap().to_path_buf()).collect()
    };
    let files = relative(&here);
    assert!(files.len() > 16, "{files:?}");
    assert_eq!(relative(&cli), files);
    for f in &files {
        assert!(std::fs::read(cli.join(f)).unwrap() == std::fs::read(here.join(f)).unwrap(), "{} differs", f.display());
    }
}

/// The file libhdf5 1.10 allocated 4 GB for (2 GiB twice in `H5T__conv_vlen`, the length of the
/// `env_args` string taken from a corrupt global heap; found by the 100 000-case run of the
/// robomimic target): `fpl import` imported it, peaking at 4.25 GB. Its reader now runs libhdf5
/// under a ceiling (`fpl_core::dataset::ceiling`): the allocation fails, the file is refused.
#[test]
fn a_file_that_makes_libhdf5_allocate_4_gb_is_refused_and_nothing_is_written() {
    refused_hostile("robomimic_heap_4gb.hdf5", "memory allocation failed");
}

/// The file libhdf5 1.10 crashes on (SIGSEGV in H5HG_read, reading the `env_args` string of a
/// corrupt global heap; found by mutating robomimic_small.hdf5): an error naming it, nothing
/// written (`fpl import` died with signal 11).
#[test]
fn a_file_that_crashes_libhdf5_is_an_error_and_nothing_is_written() {
    refused_hostile("robomimic_heap_segfault.hdf5", "nothing was imported");
}

#[test]
fn mutated_robomimic_files_are_imported_or_refused_never_a_crash() {
    let seed = std::fs::read(common::dataset_fixtures().join("robomimic_small.hdf5")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (file, project) = (dir.path().join("case.hdf5"), dir.path().join("p"));
    let worker = std::cell::RefCell::new(Worker::start());
    let run = |bytes: &[u8]| {
        std::fs::write(&file, bytes).unwrap();
        worker.borrow_mut().case("robomimic", &file, &project)
    };
    fuzz::run_within("robomimic", fuzz::cases(CI_CASES), CASE_LIMIT, &mut |_, b| run(b), &mut |m, keep| {
        let input = m.bytes(&seed);
        keep("robomimic.hdf5", input.clone());
        run(&input)
    });
    eprintln!("fuzz robomimic: the worker died on {} cases, each refused by fpl import", worker.borrow().deaths);
}

/// Every file of a dataset folder, relative to it.
fn files_of(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn mutated_lerobot_datasets_are_imported_or_refused_never_a_crash() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("lerobot");
    fpl_tests::copy_dir(&common::dataset_fixtures().join("lerobot_v30"), &root).unwrap();
    let meta = root.join("meta").join("info.json");
    let data: Vec<PathBuf> = files_of(&root).into_iter().filter(|p| *p != meta).collect();
    let mut files = vec![meta];
    // The episode metadata, one data file and one video (the others stay as they are).
    for want in ["meta/episodes", "data/", "videos/"] {
        files.extend(data.iter().find(|p| p.strip_prefix(&root).unwrap().to_string_lossy().starts_with(want)).cloned());
    }
    assert_eq!(files.len(), 4, "{files:?}");
    let project = tmp.path().join("p");
    let mut worker = Worker::start();
    fuzz::run_on_files_within("lerobot", fuzz::cases(CI_CASES), CASE_LIMIT, &files, &mut || {
        worker.case("lerobot", &root, &project)
    });
    eprintln!("fuzz lerobot: the worker died on {} cases, each refused by fpl import", worker.deaths);
    assert!(import("lerobot", &root, &project), "the restored dataset imports");
}

/// An imported project's `dataset.json` mutated: the project opens or is refused with an error,
/// and a camera frame reads or fails with an error.
#[test]
fn a_mutated_dataset_json_is_an_error_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let project = tmp.path().join("p");
    let options = fpl_core::dataset::ImportOptions::default();
    let source = common::dataset_fixtures().join("lerobot_v30");
    fpl_core::dataset::import(fpl_core::dataset::Format::Lerobot, &source, &project, &options).unwrap();
    let files = vec![project.join(fpl_core::dataset::DATASET_FILE), project.join("episodes").join("index.json")];
    let open = || -> bool {
        let Ok(Some(_info)) = fpl_core::data::DatasetInfo::read(&project) else { return false };
        let Ok(p) = fpl_core::data::Project::open(&project) else { return false };
        let Some(meta) = p.episodes().first() else { return false };
        let Some(origin) = meta.origin.as_ref() else { return false };
        let Some(camera) = origin.cameras.first() else { return false };
        fpl_core::dataset::frames::read_frame(origin, camera, meta.len, meta.len / 2).is_ok()
    };
    fuzz::run_on_files("dataset-json", fuzz::cases(CI_CASES), &files, &mut || open());
    assert!(open(), "the restored project opens and reads its frames");
}
