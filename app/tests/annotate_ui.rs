//! The Annotate view driven by keys and clicks, checked against what the preference store holds.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

mod common;

use egui_kittest::kittest::Queryable as _;
use fpl_core::data::{PreferenceStore, StoreEntry, Verdict};

fn current_pair(h: &egui_kittest::Harness<'_, fpl_app::WorkbenchApp>) -> (String, String) {
    let p = h.state().annotate.session.pair.clone().expect("a pair is on screen");
    (p.a, p.b)
}

fn type_axis(h: &mut egui_kittest::Harness<'_, fpl_app::WorkbenchApp>, row: usize, text: &str) {
    let name = if h.state().annotate.session.selected + 1 == row { format!("> {row}.") } else { format!("  {row}.") };
    h.get_by_role_and_label(egui::accesskit::Role::TextInput, &name).click();
    h.run_steps(2);
    h.get_by_role_and_label(egui::accesskit::Role::TextInput, &format!("> {row}.")).type_text(text);
    h.run_steps(2);
}

#[test]
fn type_an_axis_press_3_press_enter_stores_verdict_b() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 4);
    let mut h = common::workbench_with_project(dir.path());
    let (a, b) = current_pair(&h);
    assert!(h.state().annotate.episodes().is_some(), "{:?}", h.state().annotate.message);

    type_axis(&mut h, 1, "speed");
    h.key_press(egui::Key::Enter); // leaves the text field
    h.run_steps(2);
    h.key_press(egui::Key::Num3);
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.rows[0].verdict, Some(Verdict::B));
    h.key_press(egui::Key::Enter); // submits the pair
    common::settle(&mut h);

    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let pairs = store.active_pairs();
    assert_eq!(pairs.len(), 1, "{:?}", store.entries());
    let p = pairs[0];
    assert_eq!((p.a.as_str(), p.b.as_str()), (a.as_str(), b.as_str()));
    assert_eq!(p.labels.len(), 1);
    assert_eq!(p.labels[0].axis, "speed");
    assert_eq!(p.labels[0].verdict, Verdict::B);
    assert!(p.labels[0].seconds >= 0.0 && p.labels[0].seconds.is_finite());
    assert!(p.ended_unix_ms >= p.started_unix_ms);
    assert_eq!(p.annotator, h.state().annotate.annotator);

    // The next pair is another one, with the axis pre-filled and no verdict.
    let next = current_pair(&h);
    assert_ne!(fpl_core::oracle::sampler_key(&next.0, &next.1), fpl_core::oracle::sampler_key(&a, &b));
    let rows = &h.state().annotate.session.rows;
    assert_eq!(rows[0].text, "speed");
    assert_eq!(rows[0].verdict, None);
    h.get_by_label("1 pairs, 1 labels this session");
}

/// M marks the current step on A, the same key again ends a span, Shift+M marks B, and a click on
/// the marks strip's lower lane (B) right after ends that span there; Enter stores them with the
/// label, Ctrl+Z brings them back, Backspace and the mark's button remove them.
#[test]
fn marks_by_key_and_by_click_travel_with_the_label() {
    use fpl_core::data::{Mark, Side};
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 4);
    let mut h = common::workbench_with_project(dir.path());
    type_axis(&mut h, 1, "right peg");
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    h.state_mut().annotate.timeline.t_steps = 30.0;
    h.key_press(egui::Key::M);
    h.run_steps(1);
    h.state_mut().annotate.timeline.t_steps = 45.0;
    h.key_press(egui::Key::M);
    h.run_steps(1);
    h.state_mut().annotate.timeline.t_steps = 20.0;
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::M);
    h.run_steps(2);
    let strip = h.state().annotate.marks_strip().expect("the marks strip is drawn");
    let at = egui::pos2(strip.left() + strip.width() * 0.5, strip.bottom() - 3.0);
    h.hover_at(at);
    h.run_steps(1);
    h.drag_at(at);
    h.run_steps(1);
    h.drop_at(at);
    h.run_steps(2);
    let clicked = h.state().annotate.timeline.step();
    assert!(clicked > 20, "the click moved the timeline to the middle of the pair: step {clicked}");
    let want =
        vec![Mark { side: Side::A, step: 30, end: Some(45) }, Mark { side: Side::B, step: 20, end: Some(clicked) }];
    assert_eq!(h.state().annotate.session.rows[0].marks, want);
    h.get_by_label(&format!("B 20-{clicked} x"));
    h.key_press(egui::Key::Num1);
    h.key_press(egui::Key::Enter);
    common::settle(&mut h);
    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let pairs = store.active_pairs();
    assert_eq!(pairs.len(), 1);
    assert_eq!(pairs[0].labels[0].marks, want);
    assert!(h.state().annotate.session.rows[0].marks.is_empty(), "the next pair starts without marks");

    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    common::settle(&mut h);
    assert_eq!(h.state().annotate.session.rows[0].marks, want, "undo brings the marks back");
    h.key_press(egui::Key::Backspace);
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.rows[0].marks, want[..1]);
    h.get_by_label("A 30-45 x").click();
    h.run_steps(2);
    assert!(h.state().annotate.session.rows[0].marks.is_empty());
}

#[test]
fn clicks_give_verdicts_and_submit_and_ctrl_z_retracts() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let mut h = common::workbench_with_project(dir.path());
    let first = current_pair(&h);

    type_axis(&mut h, 1, "gentle");
    type_axis(&mut h, 2, "right peg");
    // Row 1: click its "A"; row 2: click its "=".
    h.query_all_by_label("A").next().unwrap().click();
    h.run_steps(2);
    h.query_all_by_label("=").nth(1).unwrap().click();
    h.run_steps(2);
    h.get_by_label("Submit (Enter)").click();
    common::settle(&mut h);

    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let labels: Vec<(String, Verdict)> =
        store.active_pairs()[0].labels.iter().map(|l| (l.axis.clone(), l.verdict)).collect();
    assert_eq!(labels, [("gentle".to_owned(), Verdict::A), ("right peg".to_owned(), Verdict::Equal)]);

    // Ctrl+Z: the store gets a retraction, the pair comes back with its verdicts.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    common::settle(&mut h);
    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    assert!(store.active_pairs().is_empty());
    assert!(matches!(store.entries().last(), Some(StoreEntry::Retract { .. })));
    assert_eq!(current_pair(&h), first);
    assert_eq!(h.state().annotate.session.rows[0].verdict, Some(Verdict::A));
    assert_eq!(h.state().annotate.session.pairs_done, 0);

    // After clicks (a button may hold the focus) the keys still work: 3 on the selected row.
    h.query_all_by_label("A").next().unwrap().click();
    h.run_steps(2);
    h.key_press(egui::Key::Num3);
    h.run_steps(2);
    let selected = h.state().annotate.session.selected;
    assert_eq!(h.state().annotate.session.rows[selected].verdict, Some(Verdict::B));
}

/// Presses that arrive in one frame (a slow page under a software renderer gets several) each
/// count: three `.` then two `,` in one frame each are three steps on, two back; the web test lost
/// one of its three presses before.
#[test]
fn several_step_presses_in_one_frame_each_move_one_step() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 3);
    let mut h = common::workbench_with_project(dir.path());
    h.run_steps(2);
    let start = h.state().annotate.timeline.step();
    // The harness runs a frame per queued event: these go into the next frame's input together.
    let press = |h: &mut egui_kittest::Harness<'_, fpl_app::WorkbenchApp>, key, n| {
        for _ in 0..n {
            for pressed in [true, false] {
                let e = egui::Event::Key {
                    key,
                    physical_key: None,
                    pressed,
                    repeat: false,
                    modifiers: egui::Modifiers::NONE,
                };
                h.input_mut().events.push(e);
            }
        }
        h.run_steps(1);
    };
    press(&mut h, egui::Key::Period, 3);
    assert_eq!(h.state().annotate.timeline.step(), start + 3);
    press(&mut h, egui::Key::Comma, 2);
    assert_eq!(h.state().annotate.timeline.step(), start + 1);
}

#[test]
fn arrows_move_between_rows_and_n_skips_without_storing() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let mut h = common::workbench_with_project(dir.path());
    type_axis(&mut h, 1, "speed");
    // Tab leaves the field for the next row, whose field is then clicked.
    h.key_press(egui::Key::Tab);
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.selected, 1);
    type_axis(&mut h, 2, "smooth");
    h.key_press(egui::Key::Escape);
    h.run_steps(2);
    // Shift+Tab goes up a row, not down (a plain-Tab pattern also matches with Shift held).
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::Tab);
    h.run_steps(1);
    assert_eq!(h.state().annotate.session.selected, 0);
    h.key_press(egui::Key::Tab);
    h.run_steps(1);
    assert_eq!(h.state().annotate.session.selected, 1);
    h.key_press(egui::Key::ArrowUp);
    h.run_steps(1);
    h.key_press(egui::Key::Num1);
    h.run_steps(1);
    h.key_press(egui::Key::ArrowDown);
    h.run_steps(1);
    h.key_press(egui::Key::Num2);
    h.run_steps(1);
    let rows = &h.state().annotate.session.rows;
    assert_eq!((rows[0].verdict, rows[1].verdict), (Some(Verdict::A), Some(Verdict::Equal)), "{rows:?}");
    // A verdict on the empty row (Down wraps onto it) blocks the submission until 0 takes it
    // back (the hand-labelling run found no way to clear it).
    h.key_press(egui::Key::ArrowDown);
    h.run_steps(1);
    h.key_press(egui::Key::Num3);
    h.run_steps(1);
    assert_eq!(h.state().annotate.session.rows[2].verdict, Some(Verdict::B));
    h.key_press(egui::Key::Num0);
    h.run_steps(1);
    assert_eq!(h.state().annotate.session.rows[2].verdict, None);
    // Clicking the highlighted verdict takes it back too.
    h.get_by_label("  1.").click();
    h.run_steps(1);
    let on: Vec<_> = h.get_all_by_label("A").collect();
    assert!(!on.is_empty());
    on[0].click();
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.rows[0].verdict, None, "a click on the chosen verdict clears it");

    let before = current_pair(&h);
    h.key_press(egui::Key::N);
    common::settle(&mut h);
    assert_ne!(current_pair(&h), before);
    assert!(
        !project.prefs_path().exists() || PreferenceStore::open(&project.prefs_path()).unwrap().entries().is_empty()
    );
}

#[test]
fn an_unsubmitted_pair_survives_closing_the_window() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 3);
    let mut h = common::workbench_with_project(dir.path());
    let pair = current_pair(&h);
    type_axis(&mut h, 1, "speed");
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    h.key_press(egui::Key::Num1);
    h.run_steps(2);
    h.state_mut().prepare_to_close();
    // What eframe would store, restored by the next start.
    let saved = serde_json::to_string(h.state()).unwrap();
    drop(h);
    let restored: fpl_app::WorkbenchApp = serde_json::from_str(&saved).unwrap();
    let mut h = egui_kittest::Harness::builder().with_size(egui::vec2(1280.0, 800.0)).build_eframe(move |_| restored);
    let ctx = h.ctx.clone();
    h.state_mut().open_project(dir.path(), &ctx);
    common::settle(&mut h);
    assert_eq!(current_pair(&h), pair);
    let rows = &h.state().annotate.session.rows;
    assert_eq!((rows[0].text.as_str(), rows[0].verdict), ("speed", Some(Verdict::A)));
    h.get_by_label("Restored the unsubmitted pair of the last session");
}

#[test]
fn a_folder_that_is_not_a_project_shows_a_readable_error() {
    let dir = tempfile::tempdir().unwrap();
    let h = common::workbench_with_project(dir.path());
    assert!(h.state().workspace.is_none());
    h.get_by_label_contains("not an FPL project (no fpl.toml)");
}

#[test]
fn corrupt_episode_files_are_named_in_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 2);
    for m in project.episodes() {
        std::fs::write(dir.path().join("episodes").join(format!("{}.safetensors", m.id)), b"not safetensors").unwrap();
    }
    let h = common::workbench_with_project(dir.path());
    let msg = h.state().annotate.message.clone().unwrap();
    assert!(msg.0, "not shown as an error: {msg:?}");
    assert!(msg.1.contains(".safetensors") && msg.1.contains("cannot show this pair"), "{}", msg.1);
    h.get_by_label_contains("cannot show this pair");
}

fn project_with_speed_label(dir: &std::path::Path) -> fpl_core::data::Project {
    let project = common::small_project(dir, 3);
    let ids: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    let mut store = PreferenceStore::open(&project.prefs_path()).unwrap();
    store
        .append_pair(fpl_core::data::PairRecord {
            id: String::new(),
            annotator: "someone-else".into(),
            a: ids[0].clone(),
            b: ids[1].clone(),
            started_unix_ms: 1,
            ended_unix_ms: 2,
            labels: vec![fpl_core::data::AxisLabel {
                axis: "speed".into(),
                verdict: Verdict::A,
                seconds: 1.0,
                marks: Vec::new(),
            }],
            submission: String::new(),
            content: Vec::new(),
        })
        .unwrap();
    project
}

#[test]
fn typing_offers_known_axes_and_clicking_one_fills_the_row() {
    let dir = tempfile::tempdir().unwrap();
    project_with_speed_label(dir.path());
    let mut h = common::workbench_with_project(dir.path());
    type_axis(&mut h, 1, "sp");
    h.get_by_label("speed (1)").click();
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.rows[0].text, "speed");
}

#[test]
fn a_phrasing_like_a_known_axis_gets_the_synonym_question() {
    let dir = tempfile::tempdir().unwrap();
    project_with_speed_label(dir.path());
    let mut h = common::workbench_with_project(dir.path());
    type_axis(&mut h, 1, "fast");
    h.key_press(egui::Key::Enter);
    let start = std::time::Instant::now();
    while h.query_by_label_contains("looks like your axis 'speed'").is_none() {
        assert!(start.elapsed().as_secs() < 120, "no synonym question: {:?}", h.state().annotate.message);
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    h.get_by_label("Use 'speed'").click();
    h.run_steps(2);
    assert_eq!(h.state().annotate.session.rows[0].text, "speed");
}

#[test]
fn most_uncertain_queue_shows_the_pair_the_model_is_least_sure_about() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 4);
    let ids: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    // A reward model's files as `fpl reward train` leaves them (only what the queue reads).
    let model = dir.path().join("models").join("m1");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::write(dir.path().join("models").join("current_reward.txt"), "m1").unwrap();
    let stats = serde_json::json!({
        "axes": ["speed"], "mu": [0.0], "sigma": [1.0], "data_hash": "x", "mode": "text", "best_epoch": 1,
        "val_acc": [null], "n_train_pairs": 1, "n_val_pairs": 0, "trained_unix_ms": 0
    });
    std::fs::write(model.join("stats.json"), stats.to_string()).unwrap();
    // ids[1] and ids[3] score the same: the only uncertain pair.
    let scores = serde_json::json!({ "returns": {
        ids[0].clone(): [-6.0], ids[1].clone(): [0.0], ids[2].clone(): [6.0], ids[3].clone(): [0.05]
    }});
    std::fs::write(model.join("scores.json"), scores.to_string()).unwrap();

    let mut h = egui_kittest::Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_eframe(|cc| fpl_app::WorkbenchApp::fresh(cc));
    h.state_mut().annotate.queue_mode = fpl_app::annotate::QueueMode::MostUncertain;
    let ctx = h.ctx.clone();
    h.state_mut().open_project(dir.path(), &ctx);
    common::settle(&mut h);
    assert!(h.state().workspace.as_ref().unwrap().scores.is_some());
    let (a, b) = current_pair(&h);
    assert_eq!(fpl_core::oracle::sampler_key(&a, &b), fpl_core::oracle::sampler_key(&ids[1], &ids[3]));
}

#[test]
fn a_corrupt_episode_index_is_named_in_the_error() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 2);
    std::fs::write(dir.path().join("episodes").join("index.json"), b"{ not json").unwrap();
    let h = common::workbench_with_project(dir.path());
    assert!(h.state().workspace.is_none());
    let err = h.state().error.clone().unwrap();
    assert!(err.contains("index.json"), "{err}");
    h.get_by_label_contains("index.json");
}

#[test]
fn a_failed_write_brings_the_pair_back_with_its_verdicts() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let mut h = common::workbench_with_project(dir.path());
    let pair = current_pair(&h);
    // The store file cannot be written: a folder sits where it should be.
    std::fs::create_dir_all(project.prefs_path()).unwrap();
    type_axis(&mut h, 1, "speed");
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    h.key_press(egui::Key::Num1);
    h.run_steps(2);
    h.key_press(egui::Key::Enter);
    common::settle(&mut h);
    assert_eq!(current_pair(&h), pair);
    let rows = &h.state().annotate.session.rows;
    assert_eq!((rows[0].text.as_str(), rows[0].verdict), ("speed", Some(Verdict::A)));
    assert_eq!(h.state().annotate.session.pairs_done, 0);
    h.get_by_label_contains("not saved");
}
