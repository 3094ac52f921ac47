//! The Data view: Episodes, filters, import and export.

/// Draws the Data view.
pub fn data_ui(ui: &mut egui::Ui) {
    super::empty_state_ui(ui, "Data", "Open a project folder to list its episodes.");
}
