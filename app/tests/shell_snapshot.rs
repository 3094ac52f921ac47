//! The workbench shell rendered headless with wgpu (lavapipe) and compared against screenshots/.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

fn shell_harness() -> Harness<'static, fpl_app::WorkbenchApp> {
    Harness::builder().with_size(egui::vec2(1280.0, 800.0)).wgpu().build_eframe(|cc| fpl_app::WorkbenchApp::fresh(cc))
}

#[test]
fn shell_snapshot() {
    let mut harness = shell_harness();
    harness.run();
    for tab in ["Annotate", "Inspect", "Steer", "Train", "Data"] {
        assert!(harness.query_all_by_label(tab).next().is_some(), "tab {tab} missing");
    }
    harness.snapshot("shell_empty");
}

#[test]
fn clicking_a_tab_switches_the_view() {
    let mut harness = shell_harness();
    harness.run();
    harness.get_by_label("Data").click();
    harness.run();
    assert_eq!(harness.state().view, fpl_app::views::View::Data);
    harness.get_by_label_contains("Open a project folder to list its episodes");
}
