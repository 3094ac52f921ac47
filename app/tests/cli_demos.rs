//! `fpl demos` on real generated data: summary, refusal to overwrite, --force, wrong task.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_app::cli::demos;
use fpl_core::data::{Project, Source, TaskKind};

#[test]
fn demos_are_written_and_never_overwritten_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("proj");
    let text = demos::run(TaskKind::BimodalSquare, 4, 1, &root, false).unwrap();
    assert!(text.contains("4 demos of bimodal-square"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("all")), "{text}");
    let p = Project::open(&root).unwrap();
    assert_eq!(p.episodes().iter().filter(|m| m.source == Source::Demo).count(), 4);
    assert!(p.scene().unwrap().geoms.iter().any(|g| g.name == "peg_right"));

    let index = std::fs::read(root.join("episodes/index.json")).unwrap();
    let err = demos::run(TaskKind::BimodalSquare, 2, 2, &root, false).unwrap_err().to_string();
    assert!(err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(root.join("episodes/index.json")).unwrap(), index, "refused run changed nothing");

    let err = demos::run(TaskKind::ObjectRearrangement, 2, 0, &root, false).unwrap_err();
    assert!(format!("{err:#}").contains("holds bimodal-square"), "{err:#}");

    demos::run(TaskKind::BimodalSquare, 2, 2, &root, true).unwrap();
    let p = Project::open(&root).unwrap();
    assert_eq!(p.episodes().len(), 2, "--force replaced the demos");
    assert_eq!(std::fs::read_dir(root.join("episodes")).unwrap().count(), 3, "two episode files plus the index");

    let err = demos::run(TaskKind::BimodalSquare, 0, 0, &root, true).unwrap_err().to_string();
    assert!(err.contains("at least 1"), "{err}");
}
