//! The screenshot suite: every view in its important states (an empty project, a pair
//! mid-annotation, reward curves with event markers, a training job, a steered episode, an
//! episode preview), rendered by wgpu (lavapipe) at 1280 x 800, a fixed time, camera and seed, and
//! compared against screenshots/ with the threshold of `kittest.toml` (0.6: a pixel counts as
//! different above that colour distance; any differing pixel fails). `UPDATE_SNAPSHOTS=true
//! scripts/test.sh` rewrites the ones that differ.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

/// A fixed folder per test: the status bar shows the path, so it must not vary between runs.
fn fixed_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}

fn gpu_workbench(dir: &std::path::Path) -> Harness<'static, fpl_app::WorkbenchApp> {
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .wgpu()
        .build_eframe(|cc| fpl_app::WorkbenchApp::fresh(cc));
    let ctx = h.ctx.clone();
    h.state_mut().open_project(dir, &ctx);
    common::settle(&mut h);
    h
}

/// The notice shows the open time and the annotator the user name: fix both.
fn fix_volatile(h: &mut Harness<'static, fpl_app::WorkbenchApp>) {
    h.state_mut().notice = Some("Opened the test project".into());
    h.state_mut().annotate.annotator = "human:test".into();
}

#[test]
fn annotate_view_snapshot() {
    let dir = fixed_dir("fpl-snapshot-annotate");
    common::small_project(&dir, 3);
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.state_mut().annotate.timeline.t_steps = 150.0;
    // The pair timer counts from "now": it shows 0 s whatever the loading took.
    let now = h.ctx.input(|i| i.time);
    h.state_mut().annotate.session.pair.as_mut().unwrap().shown_at = Some(now);
    {
        use fpl_app::annotate::AxisRow;
        use fpl_core::data::{Mark, Side};
        let session = &mut h.state_mut().annotate.session;
        session.rows = vec![
            AxisRow { text: "speed".into(), verdict: Some(fpl_core::data::Verdict::B), seconds: 1.0, marks: vec![] },
            AxisRow { text: "right peg".into(), ..AxisRow::default() },
        ];
        // A span on A and a step on B on the second row: ticks in its colour on the marks strip.
        session.rows[1].marks =
            vec![Mark { side: Side::A, step: 60, end: Some(90) }, Mark { side: Side::B, step: 150, end: None }];
        session.selected = 1;
        session.tidy_rows();
    }
    h.run_steps(3);
    h.get_by_label("Submit (Enter)");
    h.snapshot("annotate_view");
}

/// A pair of an imported LeRobot dataset: both episodes' AV1 camera videos decoded at the same
/// step, no 3D scene; then the label is submitted and stored against the imported episodes.
#[test]
fn annotate_imported_videos_snapshot() {
    let dir = fixed_dir("fpl-snapshot-imported");
    let source = common::dataset_fixtures().join("lerobot_v30");
    let options = fpl_core::dataset::ImportOptions::default();
    fpl_core::dataset::import(fpl_core::dataset::Format::Lerobot, &source, &dir, &options).unwrap();
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.state_mut().annotate.timeline.t_steps = 12.0;
    let now = h.ctx.input(|i| i.time);
    h.state_mut().annotate.session.pair.as_mut().unwrap().shown_at = Some(now);
    {
        use fpl_app::annotate::AxisRow;
        let session = &mut h.state_mut().annotate.session;
        session.rows = vec![AxisRow {
            text: "smooth motion".into(),
            verdict: Some(fpl_core::data::Verdict::A),
            seconds: 1.0,
            marks: vec![],
        }];
        session.tidy_rows();
    }
    h.run_steps(3);
    h.snapshot("annotate_imported_videos");
    let pair = h.state().annotate.session.pair.clone().unwrap();
    h.get_by_label("Submit (Enter)").click();
    common::settle(&mut h);
    let store = fpl_core::data::PreferenceStore::open(&dir.join("preferences.jsonl")).unwrap();
    let stored = store.active_pairs();
    assert_eq!(stored.len(), 1);
    assert_eq!((stored[0].a.as_str(), stored[0].b.as_str()), (pair.a.as_str(), pair.b.as_str()));
    assert!(stored[0].a.starts_with("episode_0000") && stored[0].labels[0].axis == "smooth motion");
}

#[test]
fn empty_project_snapshot() {
    let dir = fixed_dir("fpl-snapshot-empty");
    fpl_core::data::Project::create(&dir, fpl_core::data::TaskKind::BimodalSquare).unwrap();
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.run_steps(2);
    h.get_by_label("No episodes to compare");
    h.snapshot("empty_project");
}

#[test]
fn data_view_snapshot() {
    let dir = fixed_dir("fpl-snapshot-data");
    let project = common::small_project(&dir, 3);
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.get_by_label("Data").click();
    h.run_steps(2);
    let id = project.episodes()[1].id.clone();
    h.get_by_label(&id).click();
    common::settle(&mut h);
    h.get_by_label("Events");
    h.snapshot("data_view");
}

#[test]
fn inspect_view_snapshot() {
    let dir = fixed_dir("fpl-snapshot-inspect");
    common::labelled_project(&dir, true);
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.get_by_label("Inspect").click();
    common::settle(&mut h);
    assert!(h.state().inspect.model().is_some(), "{:?}", h.state().inspect.message);
    // An annotator's marks on the shown episodes' "speed" axis: wide pale lines on its curves.
    {
        use fpl_core::data::{AxisLabel, Mark, PairRecord, Side, Verdict};
        let ids = h.state().inspect.ids();
        let label = AxisLabel {
            axis: "speed".into(),
            verdict: Verdict::A,
            seconds: 1.0,
            marks: vec![Mark { side: Side::A, step: 90, end: None }, Mark { side: Side::B, step: 200, end: Some(230) }],
        };
        let record = PairRecord {
            id: String::new(),
            annotator: "human:marks".into(),
            a: ids[0].clone(),
            b: ids[1].clone(),
            started_unix_ms: 1,
            ended_unix_ms: 2,
            labels: vec![label],
            submission: "s-snapshot-marks".into(),
            content: Vec::new(),
        };
        h.state_mut().workspace.as_mut().unwrap().store.append(record).unwrap();
        common::settle(&mut h);
    }
    h.state_mut().inspect.timeline.t_steps = 150.0;
    h.run_steps(3);
    h.get_by_label("Localization");
    h.snapshot("inspect_view");
}

#[test]
fn train_view_snapshot() {
    use fpl_app::train::{Live, TrainKind};
    let dir = fixed_dir("fpl-snapshot-train");
    common::small_project(&dir, 3);
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.get_by_label("Train").click();
    h.run_steps(2);
    // A job in progress, its reports fixed: 8 of 20 epochs with a falling loss and rising accuracy.
    let epochs = 1..=8;
    let live = Live {
        total: 20,
        done: 8,
        loss: epochs.clone().map(|e| [f64::from(e), 0.69 / (1.0 + 0.3 * f64::from(e))]).collect(),
        axes: vec!["right peg".into(), "how quickly it finishes".into()],
        val_acc: vec![
            epochs.clone().map(|e| [f64::from(e), (0.5 + 0.06 * f64::from(e)).min(1.0)]).collect(),
            epochs.map(|e| [f64::from(e), (0.45 + 0.05 * f64::from(e)).min(1.0)]).collect(),
        ],
    };
    h.state_mut().train_jobs.add_stub(TrainKind::Reward, "Reward (text, 20 epochs)", live);
    h.run_steps(3);
    h.get_by_label("Cancel");
    // The spinners left of the job's name turn with the frame count: masked.
    let spinners: Vec<egui::Rect> = h
        .get_all_by_label("Reward (text, 20 epochs)")
        .map(|n| {
            let r = n.rect();
            egui::Rect::from_min_max(
                egui::pos2(r.left() - 34.0, r.top() - 5.0),
                egui::pos2(r.left() - 1.0, r.bottom() + 5.0),
            )
        })
        .collect();
    for r in spinners {
        h.mask(r);
    }
    h.snapshot("train_view");
}

#[test]
fn steer_view_snapshot() {
    use fpl_app::steer::Command;
    let dir = fixed_dir("fpl-snapshot-steer");
    common::steer_project(&dir);
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.get_by_label("Steer").click();
    common::settle(&mut h);
    assert!(h.state().steer.setup().is_some(), "{:?}", h.state().steer.message);
    // The episode is stepped on command (paused), not in real time: 16 steps, a new target for
    // the first axis, 24 steps more; each step waits for the worker to publish it.
    let step_to = |h: &mut Harness<'static, fpl_app::WorkbenchApp>, n: usize| {
        let start = std::time::Instant::now();
        while h.state().steer.live.step < n {
            let before = h.state().steer.live.step;
            h.state_mut().steer.send(Command::Step);
            while h.state().steer.live.step == before {
                h.step();
                assert!(start.elapsed().as_secs() < 60, "the episode did not step");
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        }
    };
    step_to(&mut h, 16);
    let sliders: Vec<_> = h.get_all_by_role(egui::accesskit::Role::Slider).collect();
    sliders[1].set_value_accesskit(-2.0);
    h.run_steps(2);
    step_to(&mut h, 40);
    let live = &h.state().steer.live;
    assert_eq!(live.targets.len(), 2, "{:?}", live.targets);
    assert!(live.rewards.iter().all(|c| !c.is_empty()), "{:?}", live.rewards);
    h.run_steps(3);
    h.get_by_label("Target per axis (σ)");
    h.snapshot("steer_view");
}

/// The Data view's "Import dataset..." window with a LeRobot folder chosen: its format detected,
/// the new project's folder named after it beside it.
#[test]
fn import_dialog_snapshot() {
    let dir = fixed_dir("fpl-snapshot-import-project");
    common::small_project(&dir, 3);
    let source = fixed_dir("fpl-snapshot-import-lerobot");
    std::fs::create_dir_all(source.join("meta")).unwrap();
    std::fs::write(source.join("meta/info.json"), "{}").unwrap();
    let mut h = gpu_workbench(&dir);
    fix_volatile(&mut h);
    h.get_by_label("Data").click();
    h.run_steps(2);
    h.get_by_label("Import dataset...").click();
    h.state_mut().data.import.set_source(&source);
    h.run_steps(3);
    h.get_by_label("LeRobot");
    h.snapshot("import_dialog");
}
