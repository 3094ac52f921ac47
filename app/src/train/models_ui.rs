//! The Train view's list of the project's reward models (the current one marked) and policies.

use super::TrainView;

impl TrainView {
    pub(super) fn models_ui(&self, ui: &mut egui::Ui) {
        ui.heading("Models");
        ui.label("Reward models");
        if self.models.is_empty() {
            ui.weak("none yet");
        }
        for m in &self.models {
            if self.current.as_deref() == Some(m.as_str()) {
                ui.strong(format!("{m} (current)"));
            } else {
                ui.label(m);
            }
        }
        ui.label("Policies");
        if self.policies.is_empty() {
            ui.weak("none yet");
        }
        for p in &self.policies {
            ui.label(p);
        }
    }
}
