//! The Steer view's episode controls: policy, seed, Run/Pause/Step/Reset, speed, Rerun streaming.

use super::SteerView;
use crate::steer::Command;
use crate::workspace::Workspace;

impl SteerView {
    pub(super) fn controls_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        ui.heading("Episode");
        let before = self.policy_id.clone();
        egui::ComboBox::from_label("policy").selected_text(self.policy_id.clone().unwrap_or_default()).show_ui(
            ui,
            |ui| {
                for p in &self.policies {
                    ui.selectable_value(&mut self.policy_id, Some(p.clone()), p);
                }
            },
        );
        if self.policy_id != before {
            self.load_policy(ws, ui.ctx());
        }
        if self.session.is_none() {
            if self.setup_load.is_some() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("Loading the policy...");
                });
            }
            return;
        }
        ui.horizontal(|ui| {
            let label = ui.label("seed");
            ui.add(egui::DragValue::new(&mut self.seed)).labelled_by(label.id);
        });
        let live = self.live.clone();
        ui.horizontal(|ui| {
            let finished = live.end.is_some();
            if live.running {
                if ui.button("Pause").clicked() {
                    self.send(Command::Pause);
                }
            } else if ui.add_enabled(!finished, egui::Button::new("Run")).clicked() {
                self.send(Command::Run);
            }
            if ui.add_enabled(!live.running && !finished, egui::Button::new("Step")).clicked() {
                self.send(Command::Step);
            }
            if ui.button("Reset").on_hover_text("A new episode from the seed, with the current target").clicked() {
                self.send(Command::Target(self.sliders.clone()));
                self.send(Command::Reset(self.seed));
            }
        });
        ui.horizontal(|ui| {
            let label = ui.label("speed");
            let r = ui
                .add(egui::Slider::new(&mut self.speed, 0.25..=8.0).logarithmic(true).suffix("x"))
                .labelled_by(label.id);
            if r.changed() {
                self.send(Command::Speed(self.speed));
            }
        });
        let horizon = self.setup().map_or(0, |s| s.horizon);
        if live.running {
            ui.label(format!(
                "step {} / {horizon} · {:.1} steps/s (real time: {:.0})",
                live.step,
                live.steps_per_sec,
                fpl_core::sim::CONTROL_HZ * live.speed
            ));
        } else {
            ui.label(format!("step {} / {horizon}", live.step));
        }
        if ui.checkbox(&mut self.rerun, "Stream to Rerun").changed() {
            self.send(Command::Rerun(self.rerun));
        }
        if let Some(r) = &self.live.rerun {
            ui.weak(r);
        }
        if let Some(e) = &self.live.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
    }
}
