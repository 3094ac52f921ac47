//! The Annotate view's centre: episodes A and B in 3D side by side, their headers and the timeline.

use fpl_core::data::EpisodeMeta;

use super::AnnotateView;
use crate::media::episode_view_ui;
use crate::workspace::Workspace;

impl AnnotateView {
    fn header_ui(&self, ui: &mut egui::Ui, side: &str, meta: Option<&EpisodeMeta>) {
        ui.horizontal(|ui| {
            ui.strong(side);
            let Some(m) = meta else {
                ui.weak("loading...");
                return;
            };
            ui.label(format!("{} steps", m.len));
            // What the robot was asked (an imported dataset's words): not the outcome, shown blind too.
            if let Some(words) = m.origin.as_ref().and_then(fpl_core::data::Origin::task_words) {
                ui.label(format!("\"{words}\""));
            }
            if self.blind {
                ui.weak("(blind: outcome hidden)");
            } else {
                ui.label(&m.id);
                ui.label(format!("{:?}", m.source).to_lowercase());
                ui.label(if m.success { "success" } else { "no success" });
                if !m.mode.is_empty() {
                    ui.label(format!("mode {}", m.mode));
                }
            }
        });
    }

    pub(super) fn pair_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        if let Some((true, msg)) = &self.message {
            ui.colored_label(ui.visuals().error_fg_color, msg);
        }
        if ws.project.episodes().len() < 2 {
            crate::views::empty_state_ui(
                ui,
                "No episodes to compare",
                "This project has fewer than two episodes. Generate demos with \
                 `fpl demos --project DIR`, then reopen the project.",
            );
            return;
        }
        if self.queue_empty {
            crate::views::empty_state_ui(
                ui,
                "No pairs left",
                "Every pair of this project is labelled by this annotator.",
            );
            return;
        }
        let len = self.pair_len();
        let t = self.timeline.tick(ui.ctx(), ws.rate_hz, len);
        let metas = self.session.pair.as_ref().map(|p| (ws.project.episode_meta(&p.a), ws.project.episode_meta(&p.b)));
        let (meta_a, meta_b) = metas.unwrap_or((None, None));
        let gap = ui.spacing().item_spacing.x;
        let w = ((ui.available_width() - gap) / 2.0).max(50.0);
        // Views about as tall as wide, at most.
        let h = (ui.available_height() - 100.0).min(w * 0.9).max(80.0);
        ui.horizontal(|ui| {
            for (side, meta, idx) in [("A", meta_a, 0usize), ("B", meta_b, 1)] {
                ui.vertical(|ui| {
                    ui.set_width(w);
                    self.header_ui(ui, side, meta);
                    let episode = self.episodes.as_ref().map(|(a, b)| if idx == 0 { a } else { b });
                    let camera = if idx == 0 || self.link_cameras { &mut self.camera_a } else { &mut self.camera_b };
                    let media = &mut self.media[idx];
                    episode_view_ui(ui, 1 + idx as u64, ws, episode, t, camera, media, egui::vec2(w, h));
                });
            }
        });
        self.timeline.ui(ui, len);
        self.marks_strip_ui(ui, len);
        let scene = ws.scene.is_ok();
        ui.horizontal(|ui| {
            if scene && ui.checkbox(&mut self.link_cameras, "Link cameras").changed() && self.link_cameras {
                self.camera_b = self.camera_a;
            }
            ui.checkbox(&mut self.blind, "Blind (hide outcome)");
            if scene {
                ui.weak("drag: orbit, right-drag: pan, scroll: zoom, double-click: reset");
            }
        });
    }
}
