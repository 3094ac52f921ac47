//! The Steer view: Steer the policy live with one slider per axis.

/// Draws the Steer view.
pub fn steer_ui(ui: &mut egui::Ui) {
    super::empty_state_ui(ui, "Steer", "Train a policy to steer it here.");
}
