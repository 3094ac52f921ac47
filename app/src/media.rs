//! What one episode looks like at step t, in Annotate, Inspect and Data: the 3D scene where the
//! project has one; else the camera frame where the episode has cameras (an imported dataset's
//! video or HDF5 frames, read on demand; native), with a picker where it has several; else its
//! state channels as plots with the step marked.

use fpl_core::data::{Episode, TaskKind};

use crate::render::{OrbitCamera, episode_frame, scene_view_ui};
use crate::workspace::Workspace;

/// The state of one episode view: the camera picked and the frame shown.
#[derive(Default)]
pub struct EpisodeView {
    /// The camera picked (index into the episode's cameras).
    pub camera: usize,
    #[cfg(feature = "native")]
    source: Option<((String, usize), fpl_core::dataset::frames::FrameSource)>,
    #[cfg(feature = "native")]
    texture: Option<((String, usize, usize), egui::TextureHandle)>,
    #[cfg(feature = "native")]
    error: Option<String>,
}

#[cfg(feature = "native")]
impl EpisodeView {
    /// The camera frame of `episode` at step `t` as a texture.
    fn texture(&mut self, ctx: &egui::Context, episode: &Episode, t: usize) -> Option<egui::TextureHandle> {
        let origin = episode.meta.origin.as_ref()?;
        let camera = origin.cameras.get(self.camera)?;
        let key = (episode.meta.id.clone(), self.camera, t);
        if let Some((k, tex)) = &self.texture
            && *k == key
        {
            return Some(tex.clone());
        }
        let source_key = (episode.meta.id.clone(), self.camera);
        if self.source.as_ref().is_none_or(|(k, _)| *k != source_key) {
            self.source = None;
            match fpl_core::dataset::frames::FrameSource::open(origin, camera, episode.meta.len) {
                Ok(s) => self.source = Some((source_key, s)),
                Err(e) => {
                    self.error = Some(e.to_string());
                    return None;
                }
            }
        }
        let (_, source) = self.source.as_mut()?;
        match source.frame(t) {
            Ok(f) => {
                self.error = None;
                let image = egui::ColorImage::from_rgb([f.width as usize, f.height as usize], &f.rgb);
                let name = format!("fpl-frame-{}-{}", episode.meta.id, camera.name);
                let tex = match self.texture.take() {
                    Some((_, mut tex)) => {
                        tex.set(image, egui::TextureOptions::LINEAR);
                        tex
                    }
                    None => ctx.load_texture(name, image, egui::TextureOptions::LINEAR),
                };
                self.texture = Some((key, tex.clone()));
                Some(tex)
            }
            Err(e) => {
                self.error = Some(e.to_string());
                None
            }
        }
    }
}

/// Draws `episode` at step `t` in `size`: the 3D scene, its camera, or its state plots.
#[allow(clippy::too_many_arguments, reason = "one view's parts, all different")]
pub fn episode_view_ui(
    ui: &mut egui::Ui,
    view_id: u64,
    ws: &Workspace,
    episode: Option<&Episode>,
    t: usize,
    orbit: &mut OrbitCamera,
    view: &mut EpisodeView,
    size: egui::Vec2,
) {
    match (&ws.scene, ws.project.task()) {
        (Ok(scene), _) => {
            let frame = episode.map(|e| episode_frame(scene, e, t)).unwrap_or_default();
            scene_view_ui(ui, view_id, frame, orbit, size);
        }
        (Err(e), task) if task != TaskKind::Dataset => {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        (Err(_), _) => {
            let Some(ep) = episode else {
                ui.allocate_exact_size(size, egui::Sense::hover());
                return;
            };
            #[cfg(feature = "native")]
            if ep.meta.origin.as_ref().is_some_and(|o| !o.cameras.is_empty()) {
                camera_ui(ui, view_id, ep, t, view, size);
                return;
            }
            // The web build decodes no camera frames: its episodes show their state.
            #[cfg(not(feature = "native"))]
            let _ = view;
            state_plot_ui(ui, view_id, ws, ep, t, size);
        }
    }
}

/// The picked camera's frame of `ep` at step `t`, fitted into `size`, a picker above it where
/// the episode has several cameras.
#[cfg(feature = "native")]
fn camera_ui(ui: &mut egui::Ui, view_id: u64, ep: &Episode, t: usize, view: &mut EpisodeView, size: egui::Vec2) {
    let cameras = ep.meta.origin.as_ref().map(|o| o.cameras.as_slice()).unwrap_or_default();
    let mut size = size;
    if cameras.len() > 1 {
        view.camera = view.camera.min(cameras.len() - 1);
        egui::ComboBox::from_id_salt(("fpl_camera", view_id)).selected_text(&cameras[view.camera].name).show_ui(
            ui,
            |ui| {
                for (i, c) in cameras.iter().enumerate() {
                    ui.selectable_value(&mut view.camera, i, &c.name);
                }
            },
        );
        size.y -= ui.spacing().interact_size.y + ui.spacing().item_spacing.y;
    }
    if let Some(tex) = view.texture(ui.ctx(), ep, t) {
        let [w, h] = tex.size().map(|v| v as f32);
        let scale = (size.x / w).min(size.y / h);
        let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
        let shown = egui::Rect::from_center_size(rect.center(), egui::vec2(w, h) * scale);
        egui::Image::new((tex.id(), shown.size())).paint_at(ui, shown);
    } else {
        let msg = view.error.clone().unwrap_or_else(|| "no frame".into());
        ui.colored_label(ui.visuals().error_fg_color, msg);
    }
}

/// Every observation channel of `ep` over its steps, the step `t` marked.
fn state_plot_ui(ui: &mut egui::Ui, view_id: u64, ws: &Workspace, ep: &Episode, t: usize, size: egui::Vec2) {
    let d = ep.meta.obs_dim;
    let cursor = ui.visuals().strong_text_color();
    crate::views::still_plot(("fpl_state_plot", view_id), size.y, ep.meta.len)
        .width(size.x)
        .y_axis_min_width(36.0)
        .show(ui, |p| {
            for c in 0..d {
                let points: Vec<[f64; 2]> = (0..=ep.meta.len).map(|s| [s as f64, f64::from(ep.obs(s)[c])]).collect();
                let name = ws.channels.get(c).cloned().unwrap_or_else(|| format!("obs[{c}]"));
                p.line(egui_plot::Line::new(name, points).width(1.2));
            }
            p.vline(egui_plot::VLine::new("", t as f64).color(cursor).width(1.5));
        });
}
