//! The Annotate view: Two rollouts side by side, typed axes, one key per verdict.

/// Draws the Annotate view.
pub fn annotate_ui(ui: &mut egui::Ui) {
    super::empty_state_ui(ui, "Annotate", "Open a project (Project > Open folder...) to annotate pairs.");
}
