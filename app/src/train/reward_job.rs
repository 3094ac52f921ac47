//! The reward-training job: the form's settings, then `fpl_core::reward::train_project_until` on a
//! worker thread with per-epoch loss and per-axis validation accuracy reported live.

use std::path::PathBuf;

use fpl_core::data::Project;
use fpl_core::reward::{self, Conditioning, RewardOptions};
use serde::{Deserialize, Serialize};

use super::{Done, JobHandle, TrainJobs, TrainKind};

/// The settings of a reward run the Train view edits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RewardForm {
    /// Text-conditioned (true) or K learned heads.
    pub text_mode: bool,
    pub epochs: usize,
    pub stride: usize,
    pub seed: u64,
}

impl Default for RewardForm {
    fn default() -> Self {
        let d = RewardOptions::default();
        Self { text_mode: true, epochs: d.epochs, stride: d.stride, seed: d.seed }
    }
}

impl RewardForm {
    fn options(&self) -> RewardOptions {
        RewardOptions {
            conditioning: if self.text_mode { Conditioning::Text } else { Conditioning::Heads },
            epochs: self.epochs.max(1),
            stride: self.stride.max(1),
            seed: self.seed,
            ..RewardOptions::default()
        }
    }
}

/// Starts training a reward model on the labels of the project in `root`.
pub fn spawn_reward(jobs: &mut TrainJobs, root: PathBuf, form: &RewardForm, ctx: &egui::Context) {
    let opts = form.options();
    let label = format!("Reward ({}, {} epochs)", if form.text_mode { "text" } else { "heads" }, opts.epochs);
    jobs.spawn(TrainKind::Reward, label, ctx, move |h| run(&root, &opts, h));
}

fn run(root: &std::path::Path, opts: &RewardOptions, h: &JobHandle) -> Result<Done, String> {
    let project = Project::open(root).map_err(|e| format!("cannot open {}: {e}", root.display()))?;
    let settings = fpl_core::methods::task_settings(project.task()).map_err(|e| format!("task settings: {e}"))?;
    let opts = &settings.reward_options(opts.clone());
    let cache = reward::embeddings(&project, &[]).map_err(|e| format!("axis embeddings: {e:#}"))?;
    let axes: Vec<String> = fpl_core::axes::PolicyAxes::load(root)
        .map_err(|e| e.to_string())?
        .map(|l| l.names().iter().map(|s| (*s).to_owned()).collect())
        .unwrap_or_default();
    h.report(|l| {
        l.total = opts.most_epochs();
        l.val_acc = vec![Vec::new(); axes.len()];
        l.axes.clone_from(&axes);
    });
    let trained = reward::train_project_until(&project, opts, cache.map(), &mut |r| {
        h.report(|l| {
            l.done = r.epoch;
            l.loss.push([r.epoch as f64, f64::from(r.train_loss)]);
            for (curve, acc) in l.val_acc.iter_mut().zip(&r.val_acc) {
                if let Some(a) = acc {
                    curve.push([r.epoch as f64, f64::from(*a)]);
                }
            }
        })
    })
    .map_err(|e| format!("reward training failed: {e}; the previous model stays current"))?;
    let mut summary = format!(
        "{}: best epoch {} of {}, validation accuracy {}",
        trained.name,
        trained.outcome.best_epoch,
        trained.outcome.reports.len(),
        trained
            .stats
            .axes
            .iter()
            .zip(&trained.stats.val_acc)
            .map(|(n, a)| format!("{n} {}", a.map_or("-".into(), |a| format!("{a:.2}"))))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if trained.stats.refit {
        summary += &format!("; then refitted on all {} pairs", trained.stats.n_pairs());
    }
    if let Some(s) = &trained.outcome.stopped {
        summary += &format!(" (warning: {s})");
    }
    let scores = crate::workspace::load_scores(root).unwrap_or_default();
    Ok(Done { summary, reward_model: Some(trained.name), scores })
}
