//! The Inspect view on a real trained reward model: the cursor follows a drag on the curves and
//! the 3D playback follows the cursor, playback moves the cursor, the toggles change the curves, a
//! text probe scores a new phrasing, and a model that does not fit the project is refused.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use egui_kittest::kittest::Queryable as _;

fn inspect(dir: &std::path::Path) -> egui_kittest::Harness<'static, fpl_app::WorkbenchApp> {
    let mut h = common::workbench_with_project(dir);
    h.get_by_label("Inspect").click();
    common::settle(&mut h);
    assert!(h.state().inspect.model().is_some(), "{:?}", h.state().inspect.message);
    h
}

#[test]
fn dragging_the_cursor_moves_the_playback_and_playing_moves_the_cursor() {
    let dir = tempfile::tempdir().unwrap();
    common::labelled_project(dir.path(), true);
    let mut h = inspect(dir.path());
    let (rect, transform) = h.state().inspect.plot_areas()[0];
    let step_at = |t: &egui_plot::PlotTransform, p: egui::Pos2| t.value_from_position(p).x.round() as usize;
    let y = rect.center().y;
    let from = egui::pos2(rect.left() + rect.width() * 0.2, y);
    let to = egui::pos2(rect.left() + rect.width() * 0.6, y);
    h.drag_at(from);
    h.run_steps(2);
    let at_press = h.state().inspect.frame();
    assert_eq!(at_press, step_at(&transform, from), "a press puts the cursor there");
    h.hover_at(to);
    h.run_steps(2);
    h.drop_at(to);
    h.run_steps(2);
    let frame = h.state().inspect.frame();
    assert_eq!(frame, step_at(&transform, to));
    assert!(frame > at_press + 10, "the drag moved the playback: {at_press} -> {frame}");
    // Every plot shares the step axis: the second axis's plot maps the same x to the same step.
    let (_, second) = h.state().inspect.plot_areas()[1];
    assert_eq!(step_at(&second, to), frame);

    // Playing moves the cursor (the cursor is the playback's step).
    h.state_mut().inspect.timeline.playing = true;
    h.run_steps(20);
    assert!(h.state().inspect.frame() > frame, "{} <= {frame}", h.state().inspect.frame());
}

#[test]
fn probe_toggles_and_a_refused_model() {
    let dir = tempfile::tempdir().unwrap();
    common::labelled_project(dir.path(), true);
    let mut h = inspect(dir.path());
    let ids = h.state().inspect.ids();
    assert_eq!(ids.len(), 2);
    // The curves of both episodes on every policy axis come from the model's cache at once.
    let m = h.state().inspect.model().unwrap();
    for id in &ids {
        assert_eq!(m.curves[id].len(), m.axes().len());
    }
    assert_eq!(m.localization.len(), m.axes().len());
    h.get_by_label("Cumulative (running sum; ends at r)").click();
    h.get_by_label("Standardized (sigma units)").click();
    h.run_steps(2);
    assert!(h.state().inspect.cumulative && h.state().inspect.standardized);

    // The probe scores a phrasing no annotator typed.
    h.state_mut().inspect.probe_text = "placed it gently".into();
    h.get_by_label("Probe").click();
    common::settle(&mut h);
    let p = h.state().inspect.probe().unwrap();
    assert_eq!(p.text, "placed it gently");
    assert_eq!(p.curves.len(), 2);
    assert!(p.curves.iter().all(|(_, g)| g.len() > 3 && g.iter().all(|v| v.is_finite())));
    h.get_by_label_contains("probe: 'placed it gently'");

    // A copy of the model that reads other observations is refused with the reason shown.
    let models = dir.path().join("models");
    let name = fpl_core::reward::current_model(dir.path()).unwrap();
    let alien = models.join("alien");
    std::fs::create_dir_all(&alien).unwrap();
    for f in std::fs::read_dir(models.join(&name)).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, alien.join(f.file_name().unwrap())).unwrap();
    }
    let cfg_path = alien.join("config.json");
    let mut cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["obs_mean"] = serde_json::json!([0.0, 0.0, 0.0]);
    std::fs::write(&cfg_path, cfg.to_string()).unwrap();
    let ctx = h.ctx.clone();
    {
        let app = h.state_mut();
        let ws = app.workspace.as_ref().unwrap();
        app.inspect.set_compare(ws, Some("alien".into()), &ctx);
    }
    common::settle(&mut h);
    let msg = h.state().inspect.message.clone().unwrap_or_default();
    assert!(msg.contains("model refused") && msg.contains("3-D observations"), "{msg}");
    assert!(h.state().inspect.compare_model().is_none());
    h.get_by_label_contains("model refused");
    assert!(h.state().inspect.model().is_some(), "the current model stays");
}

/// A mark stored on a phrasing of a policy axis shows on that axis's curves of its episode (the
/// marks index of the workspace maps the phrasing to the axis), on the right side's episode only.
#[test]
fn marks_on_a_phrasing_show_on_its_policy_axis() {
    use fpl_core::data::{AxisLabel, Mark, PairRecord, PreferenceStore, Side, Verdict};
    let dir = tempfile::tempdir().unwrap();
    common::labelled_project(dir.path(), true);
    let axes = fpl_core::axes::PolicyAxes::load(dir.path()).unwrap().unwrap();
    let group = axes.axes.iter().max_by_key(|g| g.phrasings.len()).unwrap();
    let phrasing = group.phrasings.iter().find(|p| **p != group.name).unwrap_or(&group.name).clone();
    let project = fpl_core::data::Project::open(dir.path()).unwrap();
    let (a, b) = (project.episodes()[0].id.clone(), project.episodes()[1].id.clone());
    let mut store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let mark = |side, step, end| Mark { side, step, end };
    store
        .append_pair(PairRecord {
            id: String::new(),
            annotator: "human:marks".into(),
            a: a.clone(),
            b: b.clone(),
            started_unix_ms: 1,
            ended_unix_ms: 2,
            labels: vec![AxisLabel {
                axis: phrasing.clone(),
                verdict: Verdict::A,
                seconds: 1.0,
                marks: vec![mark(Side::A, 40, None), mark(Side::B, 70, Some(80))],
            }],
            submission: "s-marks".into(),
            content: Vec::new(),
        })
        .unwrap();
    drop(store);
    let h = inspect(dir.path());
    let ws = h.state().workspace.as_ref().unwrap();
    assert_eq!(ws.marks_on(&a, &group.name), [(40, 40)], "'{phrasing}' of axis '{}'", group.name);
    assert_eq!(ws.marks_on(&b, &group.name), [(70, 80)]);
    let other = axes.axes.iter().find(|g| g.name != group.name).unwrap();
    assert!(ws.marks_on(&a, &other.name).is_empty(), "a mark stays on its own axis");
}
