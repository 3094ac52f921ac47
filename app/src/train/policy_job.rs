//! The policy-training job: a recipe (`fpl`, `bc`, `oracle`) and `fpl_core::policy::train_on` on a
//! worker thread, with the loss reported every few steps and cancel between reports.

use std::path::PathBuf;

use fpl_core::data::Project;
use fpl_core::methods::Method;
use fpl_core::policy::{self, PolicyOptions, PolicyTrainSettings};
use serde::{Deserialize, Serialize};

use super::{Done, JobHandle, TrainJobs, TrainKind};

/// The methods the Train view offers.
pub const METHODS: [Method; 3] = [Method::Fpl, Method::Bc, Method::Oracle];

/// The settings of a policy run the Train view edits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolicyForm {
    pub method: Method,
    pub steps: usize,
    pub batch: usize,
    pub seed: u64,
}

impl Default for PolicyForm {
    fn default() -> Self {
        let d = PolicyTrainSettings::default();
        Self { method: Method::Fpl, steps: d.steps, batch: d.batch, seed: d.seed }
    }
}

/// Starts training a policy on the project in `root`.
pub fn spawn_policy(jobs: &mut TrainJobs, root: PathBuf, form: &PolicyForm, ctx: &egui::Context) {
    let form = form.clone();
    let label = format!("Policy ({}, {} steps)", form.method, form.steps);
    jobs.spawn(TrainKind::Policy, label, ctx, move |h| run(&root, &form, h));
}

fn run(root: &std::path::Path, form: &PolicyForm, h: &JobHandle) -> Result<Done, String> {
    let project = Project::open(root).map_err(|e| format!("cannot open {}: {e}", root.display()))?;
    let recipe = fpl_core::methods::recipe(&project, form.method).map_err(|e| format!("policy recipe: {e}"))?;
    // The task's settings (core/src/methods/task_settings/), with the form's steps, batch and seed.
    let base = fpl_core::methods::task_settings(project.task()).map_err(|e| format!("task settings: {e}"))?;
    let base = base.policy_options();
    let opts = PolicyOptions {
        train: PolicyTrainSettings {
            steps: form.steps.max(1),
            batch: form.batch.max(1),
            seed: form.seed,
            ..base.train
        },
        // Trained under a scratch id and moved into place only when it ran to the end, so a
        // cancelled or failed run leaves the previous policy of this id as it was.
        id: Some(format!("{}-s{}.partial", form.method, form.seed)),
        ..base
    };
    h.report(|l| l.total = opts.train.steps);
    let mut cancelled = false;
    let trained = policy::train_on(&project, &recipe, &opts, &mut |r| {
        let go_on = h.report(|l| {
            l.done = r.step;
            l.loss.push([r.step as f64, f64::from(r.loss)]);
        });
        cancelled |= !go_on;
        go_on
    })
    .map_err(|e| format!("policy training failed: {e}"))?;
    if cancelled {
        let _ = std::fs::remove_dir_all(&trained.dir);
        return Err(format!("cancelled at step {}; nothing was saved", h.live().done));
    }
    let id = format!("{}-s{}", form.method, form.seed);
    let dir = policy::policy_dir(root, &id);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| format!("cannot replace {}: {e}", dir.display()))?;
    }
    std::fs::rename(&trained.dir, &dir).map_err(|e| format!("cannot move the policy to {}: {e}", dir.display()))?;
    let t = &trained.training;
    let mut summary = format!(
        "policy {id} ({}) on {} episodes, {} samples, saved to {}",
        form.method,
        t.n_episodes,
        t.n_samples,
        dir.display()
    );
    if let Some((s, l)) = t.losses.last() {
        summary += &format!(", final loss {l:.4} at step {s}");
    }
    if let Some(s) = &t.stopped {
        summary += &format!(" (warning: {s})");
    }
    Ok(Done { summary, reward_model: None, scores: None })
}
