//! Background jobs (open a project, generate the default demos, import/export, file dialogs):
//! each runs on a named thread through poll-promise and reports progress the status bar shows.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use poll_promise::Promise;

use crate::workspace::LoadedProject;

/// What a file dialog was opened for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickPurpose {
    OpenProject,
    ImportJsonl,
    ImportFplFolder,
    ExportFplFolder,
    ExportCsv,
}

/// The result a finished job hands to the UI.
pub enum JobOutput {
    /// A project was opened (or why not).
    Opened(Box<Result<LoadedProject, String>>),
    /// A file dialog closed: the chosen path, or `None` when cancelled or unavailable.
    Picked { purpose: PickPurpose, path: Option<PathBuf> },
    /// Preferences were imported: the store must be re-read.
    Imported(Result<String, String>),
    /// A job with a message for the status bar.
    Message(Result<String, String>),
}

/// Progress of a job: `done` of `total` (total 0 = unknown).
#[derive(Default)]
pub struct Progress {
    pub done: AtomicUsize,
    pub total: AtomicUsize,
}

impl Progress {
    /// (done, total).
    pub fn get(&self) -> (usize, usize) {
        (self.done.load(Ordering::Relaxed), self.total.load(Ordering::Relaxed))
    }
}

struct Job {
    label: String,
    progress: Arc<Progress>,
    promise: Promise<JobOutput>,
}

/// The running jobs.
#[derive(Default)]
pub struct Jobs {
    running: Vec<Job>,
}

impl Jobs {
    /// Starts `work` on a thread called `fpl-job`; the UI is woken when it ends.
    pub fn spawn(
        &mut self,
        label: impl Into<String>,
        ctx: &egui::Context,
        work: impl FnOnce(&Progress) -> JobOutput + Send + 'static,
    ) {
        let progress = Arc::new(Progress::default());
        let (p, ctx) = (Arc::clone(&progress), ctx.clone());
        let promise = Promise::spawn_thread("fpl-job", move || {
            let out = work(&p);
            ctx.request_repaint();
            out
        });
        self.running.push(Job { label: label.into(), progress, promise });
    }

    /// Takes the outputs of the jobs that finished.
    pub fn poll(&mut self) -> Vec<JobOutput> {
        let mut done = Vec::new();
        let mut still = Vec::new();
        for job in self.running.drain(..) {
            match job.promise.try_take() {
                Ok(out) => done.push(out),
                Err(promise) => still.push(Job { promise, ..job }),
            }
        }
        self.running = still;
        done
    }

    /// True while any job runs.
    pub fn busy(&self) -> bool {
        !self.running.is_empty()
    }

    /// Number of running jobs.
    pub fn len(&self) -> usize {
        self.running.len()
    }

    /// True when no job runs.
    pub fn is_empty(&self) -> bool {
        self.running.is_empty()
    }

    /// The jobs with full-width progress bars (the central panel while a project is prepared).
    pub fn overview_ui(&self, ui: &mut egui::Ui) {
        ui.vertical_centered(|ui| {
            ui.add_space(ui.available_height() * 0.35);
            for job in &self.running {
                ui.heading(&job.label);
                let (done, total) = job.progress.get();
                if total > 0 {
                    ui.add(
                        egui::ProgressBar::new(done as f32 / total as f32)
                            .desired_width(420.0)
                            .text(format!("{done} / {total}")),
                    );
                } else {
                    ui.spinner();
                }
            }
        });
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
    }

    /// The jobs with their progress, for the status bar.
    pub fn status_ui(&self, ui: &mut egui::Ui) {
        if self.running.is_empty() {
            ui.weak("No background jobs");
            return;
        }
        for job in &self.running {
            ui.spinner();
            let (done, total) = job.progress.get();
            ui.label(&job.label);
            if total > 0 {
                ui.add(
                    egui::ProgressBar::new(done as f32 / total as f32)
                        .desired_width(120.0)
                        .text(format!("{done}/{total}")),
                );
            }
        }
        // Keep the spinner and the progress moving.
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
    }
}
