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

/// Labels never end up on episodes they were not given on: regenerating the same demos keeps
/// them, regenerating different ones is refused, and `--discard-labels` retracts them.
#[test]
fn replacing_labelled_demos_keeps_labels_only_where_the_episodes_stay_the_same() {
    use fpl_app::cli::annotate;
    use fpl_core::data::PreferenceStore;
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("proj");
    demos::run(TaskKind::BimodalSquare, 4, 1, &root, false).unwrap();
    annotate::run(&annotate::AnnotateArgs {
        project: &root,
        pairs: 3,
        single: false,
        mistake_rate: 0.0,
        seed: 1,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    })
    .unwrap();
    let active = || PreferenceStore::open(&Project::open(&root).unwrap().prefs_path()).unwrap().active_pairs().len();
    assert_eq!(active(), 3);

    demos::run(TaskKind::BimodalSquare, 4, 1, &root, true).unwrap();
    assert_eq!(active(), 3, "the same seed and count give the same episodes: labels stay");

    let index = std::fs::read(root.join("episodes/index.json")).unwrap();
    let err = demos::run(TaskKind::BimodalSquare, 4, 2, &root, true).unwrap_err().to_string();
    assert!(err.contains("--discard-labels") && err.contains("3 labelled pairs"), "{err}");
    assert_eq!(std::fs::read(root.join("episodes/index.json")).unwrap(), index, "nothing was replaced");
    assert_eq!(active(), 3);

    demos::run_with(TaskKind::BimodalSquare, 4, 2, &root, true, true, fpl_core::sim::expert::DemoMix::Placed).unwrap();
    assert_eq!(active(), 0, "the labels on changed demos were retracted");
    let store = PreferenceStore::open(&Project::open(&root).unwrap().prefs_path()).unwrap();
    assert_eq!(store.entries().len(), 6, "three pairs and their three retractions: the history stays");
}
