//! The Inspect view's 3D playback of episodes A and B on one timeline; its step is the curves'
//! cursor.

use super::InspectView;
use crate::media::episode_view_ui;
use crate::workspace::Workspace;

impl InspectView {
    /// The longer shown episode's length (steps), from the index.
    pub(super) fn shown_len(&self, ws: &Workspace) -> usize {
        self.ids().iter().filter_map(|id| ws.project.episode_meta(id)).map(|m| m.len).max().unwrap_or(0)
    }

    pub(super) fn playback_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let len = self.shown_len(ws);
        let t = self.timeline.tick(ui.ctx(), ws.rate_hz, len);
        let n = self.ids().len().max(1);
        let gap = ui.spacing().item_spacing.x;
        let w = ((ui.available_width() - gap * (n as f32 - 1.0)) / n as f32).max(50.0);
        let h = (ui.available_height() * 0.3).clamp(80.0, 240.0);
        let ids = self.ids();
        ui.horizontal(|ui| {
            for (i, id) in ids.iter().enumerate() {
                ui.vertical(|ui| {
                    ui.set_width(w);
                    let side = if i == 0 { "A" } else { "B" };
                    ui.horizontal(|ui| {
                        ui.strong(side);
                        ui.label(id);
                        if let Some(m) = ws.project.episode_meta(id) {
                            ui.weak(format!("{} steps, {}", m.len, if m.success { "success" } else { "no success" }));
                        }
                    });
                    let media = &mut self.media[i.min(1)];
                    let size = egui::vec2(w, h);
                    episode_view_ui(ui, 3 + i as u64, ws, self.episodes.get(i), t, &mut self.camera, media, size);
                });
            }
        });
        self.timeline.ui(ui, len);
    }
}
