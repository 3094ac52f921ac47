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
