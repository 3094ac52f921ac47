//! The Train view: start reward-model and policy training as background jobs, watch their
//! progress, loss and per-axis validation accuracy live, cancel them, and see the models the
//! project holds. The jobs belong to the app, so they keep running while other views are shown.

mod forms_ui;
mod job_ui;
mod jobs;
mod models_ui;
mod policy_job;
mod reward_job;

pub use jobs::*;

use serde::{Deserialize, Serialize};

use crate::workspace::Workspace;

/// State of the Train view; the forms are restored between runs.
#[derive(Default, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainView {
    pub reward: RewardForm,
    pub policy: PolicyForm,
    /// Reward models and policies of the project (re-read when a job ends or a project opens).
    #[serde(skip)]
    pub models: Vec<String>,
    #[serde(skip)]
    pub policies: Vec<String>,
    #[serde(skip)]
    pub current: Option<String>,
}

impl TrainView {
    /// Re-reads the project's models.
    pub fn refresh(&mut self, ws: &Workspace) {
        self.models = crate::inspect::list_models(ws.root());
        self.policies =
            fpl_core::policy::folder::list(ws.root()).into_iter().filter(|p| !p.ends_with(".partial")).collect();
        self.current = fpl_core::reward::current_model(ws.root());
    }

    /// Draws the view.
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: &Workspace, jobs: &mut TrainJobs) {
        let ctx = ui.ctx().clone();
        egui::Panel::left("fpl_train_side").default_size(300.0).min_size(260.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                self.forms_ui(ui, ws, jobs, &ctx);
                ui.separator();
                self.models_ui(ui);
            });
        });
        egui::CentralPanel::default().show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                if jobs.running.is_empty() && jobs.history.is_empty() {
                    crate::views::empty_state_ui(ui, "No training yet", "Start a reward or policy run on the left.");
                    return;
                }
                for job in &jobs.running {
                    job_ui::running_ui(ui, job);
                    ui.separator();
                }
                for done in jobs.history.iter().rev() {
                    job_ui::finished_ui(ui, done);
                    ui.separator();
                }
            });
        });
    }
}
