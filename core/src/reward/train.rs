//! Multi-axis Bradley-Terry training with a by-pair validation split and best-checkpoint keeping.

use super::data::{Comparison, LabelSet, Sequences, TextTable};
use super::model::RewardModel;
use super::step::{PackedBatch, RewardTrainer, margins};
use crate::nn::Params;
use crate::rng::Rng;
use crate::{Error, Result};

/// Optimiser settings.
#[derive(Clone, Debug)]
pub struct TrainSettings {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub seed: u64,
    /// Weight of the mark term in the loss (0: marks are not trained on).
    pub mark_weight: f64,
    /// Keep the last epoch's weights instead of the best by validation accuracy (with no
    /// validation pairs, as in a refit on every pair, no accuracy is measured).
    pub keep_last: bool,
}

/// What one epoch reports.
#[derive(Clone, Debug)]
pub struct EpochReport {
    pub epoch: usize,
    pub train_loss: f32,
    /// Validation accuracy per policy axis (None: no validation comparison on that axis).
    pub val_acc: Vec<Option<f32>>,
    pub mean_val_acc: f32,
}

/// How training ended.
#[derive(Clone, Debug)]
pub struct TrainOutcome {
    pub reports: Vec<EpochReport>,
    pub best_epoch: usize,
    /// Set when training stopped early (non-finite loss); the best earlier checkpoint was kept.
    pub stopped: Option<String>,
    /// True when `progress` asked to stop (the caller cancelled).
    pub cancelled: bool,
}

/// Accuracy per policy axis of `comps` (share with r_winner > r_loser; ties are left out) under
/// the model's weights.
pub fn accuracy(
    model: &RewardModel,
    seqs: &Sequences,
    comps: &[Comparison],
    n_axes: usize,
    text: &TextTable,
) -> Result<Vec<Option<f32>>> {
    accuracy_with(model, model.params(), seqs, comps, n_axes, text)
}

/// [`accuracy`] under the weights `params` (those being trained), in batches of 64.
fn accuracy_with(
    model: &RewardModel,
    params: &Params,
    seqs: &Sequences,
    comps: &[Comparison],
    n_axes: usize,
    text: &TextTable,
) -> Result<Vec<Option<f32>>> {
    per_axis_accuracy(comps, n_axes, &mut |chunk| {
        margins(model.net(), params, &PackedBatch::new(&model.config, seqs, chunk, text)?)
    })
}

/// Share per policy axis of `comps` whose margin r_winner - r_loser, from `margins` (called on
/// chunks of 64), is positive.
fn per_axis_accuracy(
    comps: &[Comparison],
    n_axes: usize,
    margins: &mut dyn FnMut(&[&Comparison]) -> Result<Vec<f32>>,
) -> Result<Vec<Option<f32>>> {
    let mut right = vec![0usize; n_axes];
    let mut total = vec![0usize; n_axes];
    for chunk in comps.chunks(64) {
        let refs: Vec<&Comparison> = chunk.iter().collect();
        for (c, d) in chunk.iter().zip(margins(&refs)?) {
            if let Some(a) = c.axis.filter(|&a| a < n_axes && !c.tie) {
                total[a] += 1;
                right[a] += usize::from(d > 0.0);
            }
        }
    }
    Ok(right.iter().zip(&total).map(|(&r, &t)| (t > 0).then(|| r as f32 / t as f32)).collect())
}

/// Trains `model` on `labels` with the step of `step.rs`; calls `progress` after each epoch (returning false stops after that
/// epoch: cancelled); keeps the best checkpoint by mean validation accuracy (ties: the later epoch,
/// which has seen more steps), or the last one with `keep_last`.
pub fn train(
    model: &mut RewardModel,
    seqs: &Sequences,
    labels: &LabelSet,
    text: &TextTable,
    s: &TrainSettings,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<TrainOutcome> {
    let _span = tracing::info_span!("reward_train", comparisons = labels.train.len(), seed = s.seed).entered();
    let mut trainer = RewardTrainer::new(model, s.weight_decay).with_marks(s.mark_weight as f32);
    let mut rng = Rng::derive(s.seed, 0x7EA1_0000);
    let mut order: Vec<usize> = (0..labels.train.len()).collect();
    let mut reports = Vec::new();
    let mut best: Option<(f32, usize, Params)> = None;
    let mut stopped = None;
    let mut cancelled = false;
    'epochs: for epoch in 1..=s.epochs {
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let (mut loss_sum, mut n) = (0f32, 0usize);
        for chunk in order.chunks(s.batch.max(1)) {
            let comps: Vec<&Comparison> = chunk.iter().map(|&i| &labels.train[i]).collect();
            let (value, grads) = trainer.loss_and_grads(&PackedBatch::new(&model.config, seqs, &comps, text)?)?;
            if !value.is_finite() {
                stopped =
                    Some(format!("loss became {value} in epoch {epoch}; stopped and kept the best earlier checkpoint"));
                break 'epochs;
            }
            trainer.step(&grads, s.lr);
            loss_sum += value * comps.len() as f32;
            n += comps.len();
        }
        // A finite loss can still be followed by a step that overflows the weights; such weights
        // never become a checkpoint.
        if trainer.params().values().iter().flatten().any(|v| !v.is_finite()) {
            stopped = Some(format!(
                "the weights became non-finite in epoch {epoch}; stopped and kept the best earlier checkpoint"
            ));
            break 'epochs;
        }
        // Kept whatever they score, weights trained on every pair need no accuracy.
        let val_acc = if s.keep_last && labels.val.is_empty() {
            vec![None; model.config.axes.len()]
        } else {
            let eval_set = if labels.val.is_empty() { &labels.train } else { &labels.val };
            accuracy_with(model, trainer.params(), seqs, eval_set, model.config.axes.len(), text)?
        };
        let known: Vec<f32> = val_acc.iter().flatten().copied().collect();
        let mean = if known.is_empty() { 0.0 } else { known.iter().sum::<f32>() / known.len() as f32 };
        let report = EpochReport { epoch, train_loss: loss_sum / n.max(1) as f32, val_acc, mean_val_acc: mean };
        let go_on = progress(&report);
        if s.keep_last || best.as_ref().is_none_or(|(b, _, _)| mean >= *b) {
            best = Some((mean, epoch, trainer.params().clone()));
        }
        reports.push(report);
        if !go_on {
            cancelled = true;
            break;
        }
    }
    let Some((_, best_epoch, snap)) = best else {
        return Err(Error::Diverged(stopped.unwrap_or_else(|| "training ran no epoch".into())));
    };
    drop(trainer);
    model.set_params(&snap)?;
    Ok(TrainOutcome { reports, best_epoch, stopped, cancelled })
}
