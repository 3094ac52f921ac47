//! The Inspect view: per-axis reward curves g_t of episodes A and B over time (cumulative and
//! standardised on request) with the episodes' events, a cursor synced both ways with the 3D
//! playback, the localization of each axis against its event, a second model overlaid, and a
//! text probe that scores any phrasing.

mod curves_ui;
mod localization_ui;
mod model;
mod playback_ui;
pub mod probe;
mod side_ui;

pub use model::*;

use std::sync::Arc;

use fpl_core::data::Episode;
use poll_promise::Promise;
use serde::{Deserialize, Serialize};

use crate::annotate::Timeline;
use crate::render::OrbitCamera;
use crate::workspace::Workspace;
use probe::ProbeCurves;
#[cfg(feature = "native")]
use probe::spawn_probe;

type Load<T> = Option<Promise<Result<T, String>>>;

/// State of the Inspect view; the settings part is restored between runs.
#[derive(Default, Serialize, Deserialize)]
#[serde(default)]
pub struct InspectView {
    /// Running sum of g (ends at r(tau | l)) instead of g.
    pub cumulative: bool,
    /// In sigma units of the model's dataset statistics.
    pub standardized: bool,
    pub timeline: Timeline,
    pub camera: OrbitCamera,
    /// The phrasing of the text probe.
    pub probe_text: String,
    #[serde(skip)]
    pub episode_a: Option<String>,
    #[serde(skip)]
    pub episode_b: Option<String>,
    /// The model overlaid on the current one (dotted), by name.
    #[serde(skip)]
    pub compare_name: Option<String>,
    #[serde(skip)]
    model: Option<Arc<ModelCurves>>,
    #[serde(skip)]
    compare: Option<Arc<ModelCurves>>,
    #[serde(skip)]
    model_load: Load<ModelCurves>,
    #[serde(skip)]
    compare_load: Load<ModelCurves>,
    #[serde(skip)]
    episodes: Vec<Episode>,
    /// Episode A's and B's camera pick and frame (imported datasets).
    #[serde(skip)]
    media: [crate::media::EpisodeView; 2],
    #[serde(skip)]
    episodes_load: Load<Vec<Episode>>,
    #[serde(skip)]
    probe: Option<ProbeCurves>,
    #[serde(skip)]
    probe_load: Load<ProbeCurves>,
    /// A problem shown above the curves (a refused model, a failed probe).
    #[serde(skip)]
    pub message: Option<String>,
    #[serde(skip)]
    models: Vec<String>,
    /// The Localization panel's chance levels, for the model and the pairs they were computed for.
    #[serde(skip)]
    chance: Option<localization_ui::ChanceCache>,
    /// Where the last frame drew each axis plot, and its step scale (tests drag the cursor here).
    #[serde(skip)]
    plots: Vec<(egui::Rect, egui_plot::PlotTransform)>,
}

use crate::background::spawn;

fn take<T: Send + 'static>(slot: &mut Load<T>) -> Option<Result<T, String>> {
    match slot.take()?.try_take() {
        Ok(out) => Some(out),
        Err(p) => {
            *slot = Some(p);
            None
        }
    }
}

impl InspectView {
    /// A project was opened: its first two episodes under its current model.
    pub fn on_opened(&mut self, ws: &Workspace, ctx: &egui::Context) {
        let ids: Vec<String> = ws.project.episodes().iter().take(2).map(|m| m.id.clone()).collect();
        (self.model, self.compare, self.compare_name, self.probe) = (None, None, None, None);
        self.message = None;
        self.set_episodes(ws, ids.first().cloned(), ids.get(1).cloned(), ctx);
        self.reload_model(ws, ctx);
    }

    /// (Re)loads the project's current reward model and its curves (after training, too).
    pub fn reload_model(&mut self, ws: &Workspace, ctx: &egui::Context) {
        self.models = list_models(ws.root());
        if fpl_core::reward::current_model(ws.root()).is_none() {
            return;
        }
        let project = Arc::clone(&ws.project);
        self.model_load = Some(spawn("fpl-inspect-model", ctx, move || load_model(&project, None)));
    }

    /// Shows `model` (curves precomputed into a web bundle) as the current model.
    pub fn set_model(&mut self, model: ModelCurves) {
        self.model = Some(Arc::new(model));
        self.models = vec![self.model.as_ref().map_or_else(String::new, |m| m.name().to_owned())];
        self.message = None;
    }

    /// Overlays model `name` (None: no overlay).
    pub fn set_compare(&mut self, ws: &Workspace, name: Option<String>, ctx: &egui::Context) {
        self.compare = None;
        self.compare_name.clone_from(&name);
        let Some(name) = name else { return };
        let project = Arc::clone(&ws.project);
        self.compare_load = Some(spawn("fpl-inspect-compare", ctx, move || load_model(&project, Some(&name))));
    }

    /// Shows episodes `a` and `b` (curves at once from the cache; the 3D poses are read off-thread).
    pub fn set_episodes(&mut self, ws: &Workspace, a: Option<String>, b: Option<String>, ctx: &egui::Context) {
        self.episode_a = a;
        self.episode_b = b;
        self.timeline.t_steps = 0.0;
        self.episodes.clear();
        let (ids, source) = (self.ids(), ws.episodes.clone());
        self.episodes_load =
            Some(spawn("fpl-inspect-episodes", ctx, move || ids.iter().map(|id| source.load(id)).collect()));
        self.run_probe(ws, ctx);
    }

    /// The episodes shown (A, then B if any).
    pub fn ids(&self) -> Vec<String> {
        self.episode_a.iter().chain(&self.episode_b).cloned().collect()
    }

    /// Scores the probe text on the episodes shown (no-op for an empty text).
    pub fn run_probe(&mut self, ws: &Workspace, ctx: &egui::Context) {
        let text = self.probe_text.trim().to_owned();
        let (Some(model), false) = (self.model.clone(), text.is_empty()) else {
            self.probe = None;
            return;
        };
        #[cfg(feature = "native")]
        {
            self.probe_load = Some(spawn_probe(Arc::clone(&ws.project), model, text, self.ids(), ctx.clone()));
        }
        #[cfg(not(feature = "native"))]
        {
            let _ = (ws, ctx, model);
            self.message = Some("The text probe needs the desktop workbench (no sentence encoder here).".into());
        }
    }

    /// True while a model, the episodes or a probe are being read or computed.
    pub fn is_loading(&self) -> bool {
        self.model_load.is_some()
            || self.compare_load.is_some()
            || self.episodes_load.is_some()
            || self.probe_load.is_some()
    }

    /// The current model, once loaded.
    pub fn model(&self) -> Option<&ModelCurves> {
        self.model.as_deref()
    }

    /// The overlaid model, once loaded.
    pub fn compare_model(&self) -> Option<&ModelCurves> {
        self.compare.as_deref()
    }

    /// The last probe result.
    pub fn probe(&self) -> Option<&ProbeCurves> {
        self.probe.as_ref()
    }

    /// The 3D playback's frame (the cursor's step).
    pub fn frame(&self) -> usize {
        self.timeline.step()
    }

    /// The plot areas of the last frame with their transforms.
    pub fn plot_areas(&self) -> &[(egui::Rect, egui_plot::PlotTransform)] {
        &self.plots
    }

    /// Takes what the loaders finished (the shell calls this every frame, whatever view is shown).
    pub fn poll(&mut self, ws: &Workspace, ctx: &egui::Context) {
        if let Some(out) = take(&mut self.model_load) {
            match out {
                Ok(m) => {
                    self.model = Some(Arc::new(m));
                    self.message = None;
                    self.run_probe(ws, ctx);
                }
                Err(e) => self.message = Some(e),
            }
        }
        if let Some(out) = take(&mut self.compare_load) {
            match out {
                Ok(m) => self.compare = Some(Arc::new(m)),
                Err(e) => {
                    self.compare_name = None;
                    self.message = Some(e);
                }
            }
        }
        if let Some(out) = take(&mut self.episodes_load) {
            match out {
                Ok(eps) => self.episodes = eps,
                Err(e) => self.message = Some(e),
            }
        }
        if let Some(out) = take(&mut self.probe_load) {
            match out {
                Ok(p) => self.probe = Some(p),
                Err(e) => {
                    self.probe = None;
                    self.message = Some(format!("probe: {e}"));
                }
            }
        }
    }

    /// Draws the view; `pair` is the Annotate view's current pair, offered as a shortcut.
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: &Workspace, pair: Option<(String, String)>) {
        egui::Panel::left("fpl_inspect_side").default_size(300.0).min_size(260.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui, ws, pair));
        });
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some(e) = &self.message {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            self.playback_ui(ui, ws);
            ui.separator();
            if self.model.is_none() {
                let hint = if self.model_load.is_some() {
                    "Loading the reward model and its curves..."
                } else {
                    "No reward model yet: train one in the Train view (or `fpl reward train`)."
                };
                crate::views::empty_state_ui(ui, "No curves", hint);
                return;
            }
            self.curves_ui(ui, ws);
        });
    }
}
