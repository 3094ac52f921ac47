//! Training jobs (reward model, policy) on named worker threads: the live loss and validation
//! curves the Train view plots, a cancel flag the job checks after every epoch or report, and the
//! outcome handed back to the shell. The jobs live in the app, not in a view, so they survive
//! switching views.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use poll_promise::Promise;

pub use super::policy_job::{PolicyForm, spawn_policy};

/// The policy methods the Train view offers.
pub fn policy_methods() -> &'static [fpl_core::methods::Method] {
    &super::policy_job::METHODS
}
pub use super::reward_job::{RewardForm, spawn_reward};

/// What a job trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainKind {
    Reward,
    Policy,
}

/// What a running job has reported so far (shared with its thread).
#[derive(Clone, Debug, Default)]
pub struct Live {
    /// Epochs (reward) or optimizer steps (policy) planned and done.
    pub total: usize,
    pub done: usize,
    /// (epoch or step, training loss).
    pub loss: Vec<[f64; 2]>,
    /// Policy axes of a reward job, one validation-accuracy curve each: (epoch, accuracy).
    pub axes: Vec<String>,
    pub val_acc: Vec<Vec<[f64; 2]>>,
}

/// A finished job's result.
#[derive(Clone, Debug)]
pub struct Done {
    /// The report shown in the Train view.
    pub summary: String,
    /// The reward model trained (made the project's current one).
    pub reward_model: Option<String>,
    /// The project's standardised scores under the new reward model.
    pub scores: Option<BTreeMap<String, Vec<f32>>>,
}

/// A job that ended, kept for the Train view's history.
#[derive(Clone, Debug)]
pub struct Finished {
    pub kind: TrainKind,
    pub label: String,
    pub result: Result<Done, String>,
    pub live: Live,
}

/// A running job.
pub struct TrainJob {
    pub kind: TrainKind,
    pub label: String,
    live: Arc<Mutex<Live>>,
    cancel: Arc<AtomicBool>,
    promise: Promise<Result<Done, String>>,
    /// Keeps a stub job's promise open (screenshots).
    _never: Option<poll_promise::Sender<Result<Done, String>>>,
}

impl TrainJob {
    /// A copy of what the job has reported.
    pub fn live(&self) -> Live {
        self.live.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    /// Asks the job to stop after its current epoch or report.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// True once cancel was asked.
    pub fn cancelling(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// What the job's thread gets: the live record to fill and the cancel flag to read.
pub struct JobHandle {
    pub live: Arc<Mutex<Live>>,
    pub cancel: Arc<AtomicBool>,
    ctx: egui::Context,
}

impl JobHandle {
    /// Updates the live record and wakes the UI; returns false when the job should stop.
    pub fn report(&self, update: impl FnOnce(&mut Live)) -> bool {
        update(&mut self.live.lock().unwrap_or_else(PoisonError::into_inner));
        self.ctx.request_repaint();
        !self.cancel.load(Ordering::Relaxed)
    }

    /// A copy of the live record.
    pub fn live(&self) -> Live {
        self.live.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }
}

/// The running training jobs and the ones that ended.
#[derive(Default)]
pub struct TrainJobs {
    pub running: Vec<TrainJob>,
    pub history: Vec<Finished>,
}

impl TrainJobs {
    /// Starts `work` on a thread called `fpl-train`; a panic in it becomes the job's error.
    pub fn spawn(
        &mut self,
        kind: TrainKind,
        label: impl Into<String>,
        ctx: &egui::Context,
        work: impl FnOnce(&JobHandle) -> Result<Done, String> + Send + 'static,
    ) {
        let live = Arc::new(Mutex::new(Live::default()));
        let cancel = Arc::new(AtomicBool::new(false));
        let handle = JobHandle { live: Arc::clone(&live), cancel: Arc::clone(&cancel), ctx: ctx.clone() };
        let promise = Promise::spawn_thread("fpl-train", move || {
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&handle)))
                .unwrap_or_else(|p| Err(format!("the training job crashed: {}", panic_text(&p))));
            handle.ctx.request_repaint();
            out
        });
        self.running.push(TrainJob { kind, label: label.into(), live, cancel, promise, _never: None });
    }

    /// Adds a job that never ends with `live` as its progress (screenshots of a job in progress).
    pub fn add_stub(&mut self, kind: TrainKind, label: impl Into<String>, live: Live) {
        let (sender, promise) = Promise::new();
        let job = TrainJob {
            kind,
            label: label.into(),
            live: Arc::new(Mutex::new(live)),
            cancel: Arc::new(AtomicBool::new(false)),
            promise,
            _never: Some(sender),
        };
        self.running.push(job);
    }

    /// Takes the jobs that ended (also kept in the history).
    pub fn poll(&mut self) -> Vec<Finished> {
        let mut done = Vec::new();
        let mut still = Vec::new();
        for job in self.running.drain(..) {
            match job.promise.try_take() {
                Ok(result) => {
                    let live = job.live.lock().unwrap_or_else(PoisonError::into_inner).clone();
                    done.push(Finished { kind: job.kind, label: job.label, result, live });
                }
                Err(promise) => still.push(TrainJob { promise, ..job }),
            }
        }
        self.running = still;
        self.history.extend(done.iter().cloned());
        done
    }

    /// True while a job of `kind` runs.
    pub fn runs(&self, kind: TrainKind) -> bool {
        self.running.iter().any(|j| j.kind == kind)
    }

    /// The running jobs with their progress, for the status bar.
    pub fn status_ui(&self, ui: &mut egui::Ui) {
        for job in &self.running {
            let live = job.live();
            ui.separator();
            ui.spinner();
            ui.label(&job.label);
            let frac = if live.total > 0 { live.done as f32 / live.total as f32 } else { 0.0 };
            ui.add(egui::ProgressBar::new(frac).desired_width(100.0).text(format!("{}/{}", live.done, live.total)));
        }
        if !self.running.is_empty() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(200));
        }
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
