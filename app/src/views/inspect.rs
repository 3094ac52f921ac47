//! The Inspect view: Per-axis reward curves over time, synced with playback.

/// Draws the Inspect view.
pub fn inspect_ui(ui: &mut egui::Ui) {
    super::empty_state_ui(ui, "Inspect", "Train a reward model on labelled pairs to see its curves.");
}
