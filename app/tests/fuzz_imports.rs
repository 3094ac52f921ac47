//! Hostile datasets against `fpl import` (the real binary, whose reading runs in a child process):
//! mutated robomimic files (bytes of an h5py-written file) and LeRobot datasets (info.json by its
//! values, the parquet files and the mp4 by their bytes) are imported or refused with an error,
//! never a crash, a hang or a half-written project; an imported project's mutated dataset.json is
//! an error or opens, and its frames read or fail with an error. 2 000 cases per target here (each
//! case is a process), `scripts/fuzz.sh` runs more.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use fpl_tests::fuzz;

const CI_CASES: usize = 2000;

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

/// The file libhdf5 1.10 crashes on (SIGSEGV in H5HG_read, reading the `env_args` string of a
/// corrupt global heap; found by mutating robomimic_small.hdf5): an error naming it, nothing
/// written (`fpl import` died with signal 11).
#[test]
fn a_file_that_crashes_libhdf5_is_an_error_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/hostile/robomimic_heap_segfault.hdf5");
    let project = dir.path().join("p");
    let out = Command::new(env!("CARGO_BIN_EXE_fpl"))
        .args(["import", "--from", "robomimic"])
        .arg(&file)
        .arg("--project")
        .arg(&project)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("robomimic_heap_segfault.hdf5") && err.contains("nothing was imported"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing is left beside the project");
}

#[test]
fn mutated_robomimic_files_are_imported_or_refused_never_a_crash() {
    let seed = std::fs::read(common::dataset_fixtures().join("robomimic_small.hdf5")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (file, project) = (dir.path().join("case.hdf5"), dir.path().join("p"));
    let run = |bytes: &[u8]| {
        std::fs::write(&file, bytes).unwrap();
        import("robomimic", &file, &project)
    };
    fuzz::run("robomimic", fuzz::cases(CI_CASES), &mut |_, b| run(b), &mut |m, keep| {
        let input = m.bytes(&seed);
        keep("robomimic.hdf5", input.clone());
        run(&input)
    });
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
    fuzz::run_on_files("lerobot", fuzz::cases(CI_CASES), &files, &mut || import("lerobot", &root, &project));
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
