//! The Train view: Reward and policy training as background jobs.

/// Draws the Train view.
pub fn train_ui(ui: &mut egui::Ui) {
    super::empty_state_ui(ui, "Train", "Open a project with labelled pairs to start training.");
}
