//! Annotate and Data views of a small generated project, rendered by wgpu (lavapipe) at a fixed
//! time and camera and compared against screenshots/.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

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

/// The status bar shows the temp folder and the open time: mask nothing, but fix the notice.
fn fix_volatile(h: &mut Harness<'static, fpl_app::WorkbenchApp>) {
    h.state_mut().notice = Some("Opened the test project".into());
    h.state_mut().annotate.annotator = "human:test".into();
}

#[test]
fn annotate_view_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 3);
    let mut h = gpu_workbench(dir.path());
    fix_volatile(&mut h);
    h.state_mut().annotate.timeline.t_steps = 150.0;
    {
        use fpl_app::annotate::AxisRow;
        let session = &mut h.state_mut().annotate.session;
        session.rows = vec![
            AxisRow { text: "speed".into(), verdict: Some(fpl_core::data::Verdict::B), seconds: 1.0 },
            AxisRow { text: "right peg".into(), verdict: None, seconds: 0.0 },
        ];
        session.tidy_rows();
    }
    h.run_steps(3);
    h.get_by_label("Submit (Enter)");
    let path_label = format!("Project: {}", dir.path().display());
    let rect = h.get_by_label(&path_label).rect();
    h.mask(rect);
    h.snapshot("annotate_view");
}

#[test]
fn data_view_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let mut h = gpu_workbench(dir.path());
    fix_volatile(&mut h);
    h.get_by_label("Data").click();
    h.run_steps(2);
    let id = project.episodes()[1].id.clone();
    h.get_by_label(&id).click();
    common::settle(&mut h);
    h.get_by_label("Events");
    let path_label = format!("Project: {}", dir.path().display());
    let rect = h.get_by_label(&path_label).rect();
    h.mask(rect);
    h.snapshot("data_view");
}
