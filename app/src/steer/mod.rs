//! The Steer view: one slider per policy axis (sigma units, the dataset's distribution drawn
//! under each), presets, Run/Pause/Step/Reset with a seed and a speed, the live episode in the 3D
//! view, the target per axis over time, live per-axis reward curves, and the outcome with one
//! click to add the episode to the project as a rollout.

mod controls_ui;
mod live_ui;
mod outcome_ui;
pub mod presets;
pub mod setup;
mod sliders_ui;
mod state;
mod worker;

pub use presets::{Presets, presets_path};
pub use setup::{SteerSetup, load_setup};
pub use state::*;
pub use worker::pose_of;

use std::sync::Arc;

use poll_promise::Promise;
use serde::{Deserialize, Serialize};

use crate::render::OrbitCamera;
use crate::workspace::Workspace;

/// What the Steer view asks of the shell.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SteerAction {
    /// Show the Train view (no policy yet).
    GoToTrain,
    /// Episodes were added: reopen the project.
    Reopen,
}

/// State of the Steer view; the settings part is restored between runs.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct SteerView {
    pub seed: u64,
    /// Real-time factor of the simulation.
    pub speed: f64,
    pub camera: OrbitCamera,
    /// Stream the live episode to Rerun.
    pub rerun: bool,
    /// The policy steered (by id).
    pub policy_id: Option<String>,
    /// Slider values (sigma), aligned with the policy's axes.
    #[serde(skip)]
    pub sliders: Vec<f32>,
    /// The temperature and guidance sliders (the policy's saved values when it loads).
    #[serde(skip)]
    pub sampling: Option<fpl_core::policy::Sampling>,
    #[serde(skip)]
    pub preset_name: String,
    #[serde(skip)]
    pub presets: Option<Result<Presets, String>>,
    #[serde(skip)]
    pub session: Option<LiveSession>,
    /// The last snapshot of the live episode (read once per frame).
    #[serde(skip)]
    pub live: LiveState,
    #[serde(skip)]
    setup_load: Option<Promise<Result<SteerSetup, String>>>,
    #[serde(skip)]
    add_job: Option<Promise<Result<String, String>>>,
    /// A problem or a notice shown at the top of the view.
    #[serde(skip)]
    pub message: Option<String>,
    /// The policies of the open project.
    #[serde(skip)]
    pub policies: Vec<String>,
    #[serde(skip)]
    root: Option<std::path::PathBuf>,
    /// The policy id last loaded (or tried).
    #[serde(skip)]
    loaded: Option<String>,
}

impl Default for SteerView {
    fn default() -> Self {
        Self {
            seed: 0,
            speed: 1.0,
            camera: OrbitCamera::default(),
            rerun: false,
            policy_id: None,
            sliders: Vec::new(),
            sampling: None,
            preset_name: String::new(),
            presets: None,
            session: None,
            live: LiveState::default(),
            setup_load: None,
            add_job: None,
            message: None,
            policies: Vec::new(),
            root: None,
            loaded: None,
        }
    }
}

impl SteerView {
    /// The setup of the running session.
    pub fn setup(&self) -> Option<&Arc<SteerSetup>> {
        self.session.as_ref().map(|s| &s.setup)
    }

    /// True while the policy loads or an episode is being added.
    pub fn is_loading(&self) -> bool {
        self.setup_load.is_some() || self.add_job.is_some()
    }

    /// Forgets the session (a project was opened) and lists its policies.
    pub fn on_opened(&mut self, ws: &Workspace) {
        self.session = None;
        self.setup_load = None;
        self.loaded = None;
        self.live = LiveState::default();
        self.root = Some(ws.root_buf());
        self.policies =
            fpl_core::policy::folder::list(ws.root()).into_iter().filter(|p| !p.ends_with(".partial")).collect();
        if self.policy_id.as_ref().is_none_or(|p| !self.policies.contains(p)) {
            self.policy_id = self.policies.last().cloned();
        }
        self.presets = Some(Presets::load(ws.root()));
        if let Some(Err(e)) = &self.presets {
            self.message = Some(e.clone());
        }
    }

    /// Loads the chosen policy off the UI thread; the session starts when it is ready.
    pub fn load_policy(&mut self, ws: &Workspace, ctx: &egui::Context) {
        let Some(id) = self.policy_id.clone() else { return };
        let root = ws.root_buf();
        let ctx = ctx.clone();
        self.session = None;
        self.loaded = Some(id.clone());
        self.setup_load = Some(Promise::spawn_thread("fpl-steer-load", move || {
            let out = load_setup(&root, &id);
            ctx.request_repaint();
            out
        }));
    }

    /// Sends a command to the live episode, if one runs.
    pub fn send(&self, cmd: Command) {
        if let Some(s) = &self.session {
            s.send(cmd);
        }
    }

    fn poll(&mut self, ctx: &egui::Context) -> Option<SteerAction> {
        if let Some(p) = self.setup_load.take() {
            match p.try_take() {
                Ok(Ok(setup)) => {
                    self.sliders = setup.auto.values.iter().copied().map(sliders_ui::snap).collect();
                    self.sampling = Some(setup.policy.sampling());
                    self.message = (!setup.notes.is_empty()).then(|| setup.notes.join("; "));
                    let session =
                        LiveSession::start(Arc::new(setup), self.seed, self.sliders.clone(), Some(ctx.clone()));
                    session.send(Command::Speed(self.speed));
                    if self.rerun {
                        session.send(Command::Rerun(true));
                    }
                    self.session = Some(session);
                }
                Ok(Err(e)) => self.message = Some(e),
                Err(p) => self.setup_load = Some(p),
            }
        }
        if let Some(s) = &self.session {
            self.live = s.snapshot();
        }
        if let Some(p) = self.add_job.take() {
            match p.try_take() {
                Ok(Ok(msg)) => {
                    self.message = Some(msg);
                    return Some(SteerAction::Reopen);
                }
                Ok(Err(e)) => self.message = Some(e),
                Err(p) => self.add_job = Some(p),
            }
        }
        None
    }

    /// Draws the view.
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) -> Option<SteerAction> {
        let ctx = ui.ctx().clone();
        let mut action = self.poll(&ctx);
        if self.root.as_deref() != Some(ws.root()) {
            self.on_opened(ws);
        }
        if !ws.project.task().has_simulator() {
            crate::views::empty_state_ui(
                ui,
                "Steer",
                "This project was imported from a dataset: it has no simulator to run a policy in, so \
                 there is nothing to steer live. Annotate, train and inspect rewards on its episodes.",
            );
            return action;
        }
        if self.policies.is_empty() {
            ui.vertical_centered(|ui| {
                ui.add_space(ui.available_height() * 0.3);
                ui.heading("Steer");
                ui.label("This project has no trained policy yet. Train one (Train view, Policy), then steer it here.");
                if ui.button("Train a policy...").clicked() {
                    action = Some(SteerAction::GoToTrain);
                }
            });
            return action;
        }
        if self.setup_load.is_none() && self.loaded != self.policy_id {
            self.load_policy(ws, &ctx);
        }
        if let Some(m) = self.message.clone() {
            ui.horizontal_wrapped(|ui| {
                ui.colored_label(ui.visuals().warn_fg_color, m);
                if ui.small_button("Dismiss").clicked() {
                    self.message = None;
                }
            });
        }
        egui::Panel::left("fpl_steer_side").default_size(300.0).min_size(260.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                self.controls_ui(ui, ws);
                ui.separator();
                self.sliders_ui(ui, ws);
                ui.separator();
                self.outcome_ui(ui, ws);
            });
        });
        egui::CentralPanel::default().show(ui, |ui| self.live_ui(ui));
        if self.live.running {
            ctx.request_repaint_after(std::time::Duration::from_millis(16));
        }
        action
    }
}
