//! What one episode looks like at step t, in Annotate, Inspect and Data: the 3D scene where the
//! project has one; else the camera frame where the episode has cameras (an imported dataset's
//! video, HDF5 or PNG frames, read on demand natively; in the browser, JPEG frames from the
//! bundle or from `fpl serve`: `crate::frames`), with a picker where it has several; else its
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
    texture: Option<((String, usize, usize), egui::TextureHandle)>,
    /// The pixels of the texture's frame, for the web page's test (`shown`); the desktop keeps
    /// no copy.
    #[cfg(not(feature = "native"))]
    pixels: Option<egui::ColorImage>,
    error: Option<String>,
    /// A frame was asked for (from the server) and none of this episode is on screen yet.
    waiting: bool,
}

impl EpisodeView {
    /// The camera frame of `episode` at step `t` as a texture: from the workspace's feed where it
    /// has one (a bundle's frames, the server's), else decoded from the dataset's files (native).
    fn texture(
        &mut self,
        ctx: &egui::Context,
        ws: &Workspace,
        episode: &Episode,
        t: usize,
    ) -> Option<egui::TextureHandle> {
        let key = (episode.meta.id.clone(), self.camera, t);
        self.waiting = false;
        if let Some((k, tex)) = &self.texture
            && *k == key
        {
            return Some(tex.clone());
        }
        let image = match &ws.frames {
            Some(feed) => match feed.frame(&episode.meta.id, self.camera, t) {
                crate::frames::Fetched::Ready(img) => Ok(img),
                // The episode's previous frame stays on screen until this one comes (another
                // episode's never does: a new pair shows "loading" first).
                crate::frames::Fetched::Waiting => {
                    let same = |k: &(String, usize, usize)| k.0 == key.0 && k.1 == key.1;
                    let previous = self.texture.as_ref().filter(|(k, _)| same(k)).map(|(_, tex)| tex.clone());
                    self.waiting = previous.is_none();
                    return previous;
                }
                crate::frames::Fetched::Failed(e) => Err(e),
            },
            None => self.decode(episode, t),
        };
        let image = match image {
            Ok(img) => img,
            Err(e) => {
                self.error = Some(e);
                return None;
            }
        };
        self.error = None;
        #[cfg(not(feature = "native"))]
        {
            self.pixels = Some(image.clone());
        }
        let name = format!("fpl-frame-{}-{}", episode.meta.id, self.camera);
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

    /// The camera frame on screen, (episode, camera, step), and its pixels (the web build).
    #[cfg(not(feature = "native"))]
    pub fn shown(&self) -> Option<(&(String, usize, usize), &egui::ColorImage)> {
        Some((&self.texture.as_ref()?.0, self.pixels.as_ref()?))
    }

    /// Frame `t` of the picked camera, read from the dataset's own files.
    #[cfg(feature = "native")]
    fn decode(&mut self, episode: &Episode, t: usize) -> Result<egui::ColorImage, String> {
        let origin = episode.meta.origin.as_ref().ok_or("no camera")?;
        let camera = origin.cameras.get(self.camera).ok_or("no camera")?;
        let source_key = (episode.meta.id.clone(), self.camera);
        if self.source.as_ref().is_none_or(|(k, _)| *k != source_key) {
            self.source = None;
            let s = fpl_core::dataset::frames::FrameSource::open(origin, camera, episode.meta.len)
                .map_err(|e| e.to_string())?;
            self.source = Some((source_key, s));
        }
        let (_, source) = self.source.as_mut().ok_or("no camera")?;
        let f = source.frame(t).map_err(|e| e.to_string())?;
        Ok(egui::ColorImage::from_rgb([f.width as usize, f.height as usize], &f.rgb))
    }

    /// The web build reads no dataset files: without a feed, a camera has no frames.
    #[cfg(not(feature = "native"))]
    #[allow(clippy::unused_self, reason = "the native version keeps its decoder in self")]
    fn decode(&mut self, _episode: &Episode, _t: usize) -> Result<egui::ColorImage, String> {
        Err("no frames in this bundle: export it with `fpl export-web --frames`".into())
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
            // Natively the dataset's files are read; the web build shows frames where its bundle
            // or its server has them, else the episode's state.
            let frames = cfg!(feature = "native") || ws.frames.is_some();
            if frames && ep.meta.origin.as_ref().is_some_and(|o| !o.cameras.is_empty()) {
                camera_ui(ui, view_id, ws, ep, t, view, size);
                return;
            }
            state_plot_ui(ui, view_id, ws, ep, t, size);
        }
    }
}

/// The picked camera's frame of `ep` at step `t`, fitted into `size`, a picker above it where
/// the episode has several cameras.
fn camera_ui(
    ui: &mut egui::Ui,
    view_id: u64,
    ws: &Workspace,
    ep: &Episode,
    t: usize,
    view: &mut EpisodeView,
    size: egui::Vec2,
) {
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
    if let Some(tex) = view.texture(ui.ctx(), ws, ep, t) {
        let [w, h] = tex.size().map(|v| v as f32);
        let scale = (size.x / w).min(size.y / h);
        let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
        let shown = egui::Rect::from_center_size(rect.center(), egui::vec2(w, h) * scale);
        egui::Image::new((tex.id(), shown.size())).paint_at(ui, shown);
    } else if view.waiting {
        // The frame's place kept, so that the timeline below does not jump when it comes.
        let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
        let font = egui::TextStyle::Body.resolve(ui.style());
        let color = ui.visuals().weak_text_color();
        ui.painter().text(rect.center(), egui::Align2::CENTER_CENTER, "loading the frame...", font, color);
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
