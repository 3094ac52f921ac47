//! The Inspect view's side panel: which episodes, which model and which one to overlay, the
//! cumulative and standardised toggles, the text probe, and the localization figure.

use super::InspectView;
use crate::workspace::Workspace;

fn episode_label(ws: &Workspace, id: &str) -> String {
    match ws.project.episode_meta(id) {
        Some(m) if !m.mode.is_empty() => format!("{id} ({}, {} steps)", m.mode, m.len),
        Some(m) => format!("{id} ({} steps)", m.len),
        None => id.to_owned(),
    }
}

/// What an episode picker chose.
enum Pick {
    Nothing,
    Episode(Option<String>),
}

impl InspectView {
    fn episode_combo_ui(ui: &mut egui::Ui, ws: &Workspace, side: &str, current: Option<&String>) -> Pick {
        let mut picked = Pick::Nothing;
        let text = current.map_or_else(|| "none".to_owned(), |id| episode_label(ws, id));
        let label = ui.label(format!("Episode {side}"));
        egui::ComboBox::from_id_salt(("fpl_inspect_episode", side))
            .width(ui.available_width())
            .selected_text(text)
            .show_ui(ui, |ui| {
                if side == "B" && ui.selectable_label(current.is_none(), "none").clicked() {
                    picked = Pick::Episode(None);
                }
                for m in ws.project.episodes() {
                    if ui.selectable_label(current == Some(&m.id), episode_label(ws, &m.id)).clicked() {
                        picked = Pick::Episode(Some(m.id.clone()));
                    }
                }
            })
            .response
            .labelled_by(label.id);
        picked
    }

    pub(super) fn side_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace, pair: Option<(String, String)>) {
        let ctx = ui.ctx().clone();
        ui.heading("Episodes");
        if let Pick::Episode(a) = Self::episode_combo_ui(ui, ws, "A", self.episode_a.as_ref()) {
            self.set_episodes(ws, a, self.episode_b.clone(), &ctx);
        }
        if let Pick::Episode(b) = Self::episode_combo_ui(ui, ws, "B", self.episode_b.as_ref()) {
            self.set_episodes(ws, self.episode_a.clone(), b, &ctx);
        }
        let pair_button = ui.add_enabled(pair.is_some(), egui::Button::new("Use the Annotate pair"));
        if pair_button.clicked()
            && let Some((a, b)) = pair
        {
            self.set_episodes(ws, Some(a), Some(b), &ctx);
        }
        ui.separator();
        ui.heading("Model");
        match &self.model {
            Some(m) => {
                let mode = if m.is_text() { "text-conditioned" } else { "K heads" };
                ui.label(format!("{} ({mode})", m.name()));
                let accs: Vec<String> = m
                    .axes()
                    .iter()
                    .zip(&m.stats.val_acc)
                    .map(|(n, a)| format!("{n} {}", a.map_or("-".into(), |a| format!("{a:.2}"))))
                    .collect();
                ui.weak(format!("validation accuracy: {}", accs.join(", ")));
            }
            None => {
                ui.weak("none loaded");
            }
        }
        let label = ui.label("Overlay model");
        let mut compare = self.compare_name.clone();
        egui::ComboBox::from_id_salt("fpl_inspect_compare")
            .width(ui.available_width())
            .selected_text(compare.clone().unwrap_or_else(|| "none".into()))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut compare, None, "none");
                for n in &self.models {
                    ui.selectable_value(&mut compare, Some(n.clone()), n);
                }
            })
            .response
            .labelled_by(label.id);
        if compare != self.compare_name {
            self.set_compare(ws, compare, &ctx);
        }
        ui.separator();
        ui.checkbox(&mut self.cumulative, "Cumulative (running sum; ends at r)");
        ui.checkbox(&mut self.standardized, "Standardized (sigma units)");
        ui.separator();
        ui.heading("Axis probe");
        let edit = ui.add(
            egui::TextEdit::singleline(&mut self.probe_text)
                .hint_text("type a phrasing, e.g. gently")
                .desired_width(f32::INFINITY),
        );
        let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        ui.horizontal(|ui| {
            if ui.button("Probe").clicked() || enter {
                self.run_probe(ws, &ctx);
            }
            if self.probe_load.is_some() {
                ui.spinner();
            }
        });
        ui.separator();
        self.localization_ui(ui, ws);
    }
}
