//! `fpl annotate --oracle`, `fpl axes` and `fpl prefs` on real generated episodes.

use fpl_app::cli::{annotate, axes, demos, prefs};
use fpl_core::axes::PolicyAxes;
use fpl_core::data::{PreferenceStore, PrefsFormat, Project, TaskKind};

#[test]
fn oracle_labels_group_into_policy_axes_and_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("proj");
    demos::run(TaskKind::BimodalSquare, 8, 3, &root, false).unwrap();
    let args = annotate::AnnotateArgs {
        project: &root,
        pairs: 20,
        single: false,
        mistake_rate: 0.0,
        seed: 4,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    };
    let out = annotate::run(&args).unwrap();
    assert!(out.contains("appended 20 pairs (40 labels)"), "{out}");
    // Most-uncertain pairs need a model's scores: without one, a clear refusal and nothing added.
    let err = annotate::run(&annotate::AnnotateArgs { uncertain: true, ..args }).unwrap_err().to_string();
    assert!(err.contains("--uncertain needs a trained reward model"), "{err}");
    assert_eq!(PreferenceStore::open(&root.join("preferences.jsonl")).unwrap().active_pairs().len(), 20);

    let out = axes::run(&root, true, None).unwrap();
    let l = PolicyAxes::load(&root).unwrap().unwrap();
    assert_eq!(l.axes.len(), 2, "{out}");
    assert!(l.axis_of("speed").is_some() && l.axis_of("nut on the right peg").is_some(), "{out}");
    assert_ne!(l.axis_of("speed"), l.axis_of("right peg"));

    let csv = dir.path().join("prefs.csv");
    prefs::export(&root, Some(PrefsFormat::Csv), &csv).unwrap();
    assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 41, "header + one row per label");
    let layout = dir.path().join("layout");
    prefs::export(&root, Some(PrefsFormat::Fpl), &layout).unwrap();
    let out = prefs::import(&root, &layout).unwrap();
    assert!(out.contains("imported 0 pairs") && out.contains("20 already present"), "{out}");

    // A judgement undone in the project stays undone when an older export is imported again.
    let mut store = PreferenceStore::open(&Project::open(&root).unwrap().prefs_path()).unwrap();
    let undone = store.active_pairs()[3].clone();
    store.retract(&undone.id, &undone.annotator).unwrap();
    drop(store);
    let out = prefs::import(&root, &layout).unwrap();
    assert!(out.contains("imported 0 pairs") && out.contains("1 retracted in the project"), "{out}");
    let store = PreferenceStore::open(&Project::open(&root).unwrap().prefs_path()).unwrap();
    assert_eq!(store.active_pairs().len(), 19);
    assert!(store.active_pairs().iter().all(|p| p.id != undone.id));

    // A pair naming an episode that is not in the project is refused, naming it.
    std::fs::write(layout.join("p-000001/pair.json"), r#"{"a": "demo-99999", "b": "demo-00001", "annotator": "x"}"#)
        .unwrap();
    let err = prefs::import(&root, &layout).unwrap_err().to_string();
    assert!(err.contains("demo-99999"), "{err}");
    let store = PreferenceStore::open(&Project::open(&root).unwrap().prefs_path()).unwrap();
    assert_eq!(store.active_pairs().len(), 19, "nothing was added by the refused import");
}
