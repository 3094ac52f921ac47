//! The Train view's start forms: reward model (conditioning, epochs, stride, seed) and policy
//! (method, steps, batch, seed).

use super::TrainView;
use crate::train::{TrainJobs, TrainKind, spawn_policy, spawn_reward};
use crate::workspace::Workspace;

impl TrainView {
    pub(super) fn forms_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace, jobs: &mut TrainJobs, ctx: &egui::Context) {
        ui.heading("Reward model");
        egui::Grid::new("fpl_reward_form").num_columns(2).show(ui, |ui| {
            ui.label("Conditioning");
            ui.horizontal(|ui| {
                ui.radio_value(&mut self.reward.text_mode, true, "text");
                ui.radio_value(&mut self.reward.text_mode, false, "K heads");
            });
            ui.end_row();
            let label = ui.label("Epochs");
            ui.add(egui::DragValue::new(&mut self.reward.epochs).range(1..=1000)).labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Stride");
            ui.add(egui::DragValue::new(&mut self.reward.stride).range(1..=64)).labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Seed");
            ui.add(egui::DragValue::new(&mut self.reward.seed)).labelled_by(label.id);
            ui.end_row();
        });
        let busy = jobs.runs(TrainKind::Reward);
        let start = ui.add_enabled(!busy, egui::Button::new("Train reward model"));
        if start.clicked() {
            spawn_reward(jobs, ws.root_buf(), &self.reward, ctx);
        }
        ui.weak(format!(
            "{} labelled pairs; the new model becomes the project's current one when training ends",
            ws.active_pairs.len()
        ));
        ui.separator();
        ui.heading("Policy");
        egui::Grid::new("fpl_policy_form").num_columns(2).show(ui, |ui| {
            ui.label("Method");
            ui.horizontal(|ui| {
                for m in crate::train::policy_methods() {
                    ui.radio_value(&mut self.policy.method, *m, m.name());
                }
            });
            ui.end_row();
            let label = ui.label("Steps");
            ui.add(egui::DragValue::new(&mut self.policy.steps).range(1..=100_000)).labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Batch");
            ui.add(egui::DragValue::new(&mut self.policy.batch).range(1..=4096)).labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Seed");
            ui.add(egui::DragValue::new(&mut self.policy.seed)).labelled_by(label.id);
            ui.end_row();
        });
        let busy = jobs.runs(TrainKind::Policy);
        if ui.add_enabled(!busy, egui::Button::new("Train policy")).clicked() {
            spawn_policy(jobs, ws.root_buf(), &self.policy, ctx);
        }
    }
}
