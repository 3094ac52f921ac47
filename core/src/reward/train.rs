//! Multi-axis Bradley-Terry training with a by-pair validation split and best-checkpoint keeping.

use std::collections::BTreeMap;

use candle_core::Tensor;

use super::data::{Comparison, CondKey, LabelSet, Sequences, TextTable};
use super::model::RewardModel;
use super::step::{FastReward, PackedBatch};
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

/// BT loss: mean over comparisons of -log sigmoid(r_winner - r_loser), written stably as softplus.
pub fn bt_loss(delta: &Tensor) -> Result<Tensor> {
    let neg = delta.neg()?;
    // softplus(x) = max(x, 0) + log(1 + exp(-|x|))
    let sp = (neg.relu()? + (neg.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    Ok(sp.mean_all()?)
}

pub(super) fn returns_for(
    model: &RewardModel,
    seqs: &Sequences,
    comps: &[&Comparison],
    text: &TextTable,
) -> Result<Tensor> {
    let mut items: Vec<(&str, &CondKey)> = Vec::new();
    let mut index: BTreeMap<(&str, &CondKey), u32> = BTreeMap::new();
    let mut w = Vec::with_capacity(comps.len());
    let mut l = Vec::with_capacity(comps.len());
    for c in comps {
        for (ep, out) in [(c.winner.as_str(), &mut w), (c.loser.as_str(), &mut l)] {
            let key = (ep, &c.cond);
            let i = *index.entry(key).or_insert_with(|| {
                items.push(key);
                (items.len() - 1) as u32
            });
            out.push(i);
        }
    }
    let (_, r) = model.forward(seqs, &items, text)?;
    let dev = model.device();
    let rw = r.index_select(&Tensor::from_vec(w, comps.len(), dev)?, 0)?;
    let rl = r.index_select(&Tensor::from_vec(l, comps.len(), dev)?, 0)?;
    Ok((rw - rl)?)
}

/// Accuracy per policy axis of `comps` (share with r_winner > r_loser).
pub fn accuracy(
    model: &RewardModel,
    seqs: &Sequences,
    comps: &[Comparison],
    n_axes: usize,
    text: &TextTable,
) -> Result<Vec<Option<f32>>> {
    per_axis_accuracy(comps, n_axes, &mut |chunk| Ok(returns_for(model, seqs, chunk, text)?.to_vec1::<f32>()?))
}

/// [`accuracy`] under the weights of `fast` (the packed forward pass of the training step).
fn fast_accuracy(
    fast: &FastReward,
    model: &RewardModel,
    seqs: &Sequences,
    comps: &[Comparison],
    text: &TextTable,
) -> Result<Vec<Option<f32>>> {
    per_axis_accuracy(comps, model.config.axes.len(), &mut |chunk| {
        Ok(fast.margins(&PackedBatch::new(&model.config, seqs, chunk, text)?))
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
            if let Some(a) = c.axis.filter(|&a| a < n_axes) {
                total[a] += 1;
                right[a] += usize::from(d > 0.0);
            }
        }
    }
    Ok(right.iter().zip(&total).map(|(&r, &t)| (t > 0).then(|| r as f32 / t as f32)).collect())
}

/// Trains `model` on `labels` with the hand-written step of `step.rs`; calls `progress` after each epoch (returning false stops after that
/// epoch: cancelled); keeps the best checkpoint by mean validation accuracy (ties: the later epoch,
/// which has seen more steps).
pub fn train(
    model: &RewardModel,
    seqs: &Sequences,
    labels: &LabelSet,
    text: &TextTable,
    s: &TrainSettings,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<TrainOutcome> {
    let _span = tracing::info_span!("reward_train", comparisons = labels.train.len(), seed = s.seed).entered();
    let mut fast = FastReward::new(model)?;
    let mut rng = Rng::derive(s.seed, 0x7EA1_0000);
    let mut order: Vec<usize> = (0..labels.train.len()).collect();
    let mut reports = Vec::new();
    let mut best: Option<(f32, usize, BTreeMap<String, Tensor>)> = None;
    let mut stopped = None;
    let mut cancelled = false;
    'epochs: for epoch in 1..=s.epochs {
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let (mut loss_sum, mut n) = (0f32, 0usize);
        for chunk in order.chunks(s.batch.max(1)) {
            let comps: Vec<&Comparison> = chunk.iter().map(|&i| &labels.train[i]).collect();
            let (value, grads) = fast.loss_and_grads(&PackedBatch::new(&model.config, seqs, &comps, text)?);
            if !value.is_finite() {
                stopped =
                    Some(format!("loss became {value} in epoch {epoch}; stopped and kept the best earlier checkpoint"));
                break 'epochs;
            }
            fast.adamw_step(&grads, s.lr, s.weight_decay);
            loss_sum += value * comps.len() as f32;
            n += comps.len();
        }
        let eval_set = if labels.val.is_empty() { &labels.train } else { &labels.val };
        let val_acc = fast_accuracy(&fast, model, seqs, eval_set, text)?;
        let known: Vec<f32> = val_acc.iter().flatten().copied().collect();
        let mean = if known.is_empty() { 0.0 } else { known.iter().sum::<f32>() / known.len() as f32 };
        let report = EpochReport { epoch, train_loss: loss_sum / n.max(1) as f32, val_acc, mean_val_acc: mean };
        let go_on = progress(&report);
        if best.as_ref().is_none_or(|(b, _, _)| mean >= *b) {
            fast.write_to(model)?;
            best = Some((mean, epoch, model.snapshot()?));
        }
        reports.push(report);
        if !go_on {
            cancelled = true;
            break;
        }
    }
    let Some((_, best_epoch, snap)) = best else {
        return Err(Error::Invalid(stopped.unwrap_or_else(|| "training ran no epoch".into())));
    };
    model.restore(&snap)?;
    Ok(TrainOutcome { reports, best_epoch, stopped, cancelled })
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor, Var};

    use super::bt_loss;

    /// Two comparisons with margins 1.0 and -0.5: L = (softplus(-1) + softplus(0.5)) / 2 and
    /// dL/d(delta_k) = -sigmoid(-delta_k) / 2, computed by hand.
    #[test]
    fn bt_loss_value_and_gradient_match_the_hand_computation() {
        let delta = Var::from_tensor(&Tensor::new(&[1.0f32, -0.5], &Device::Cpu).unwrap()).unwrap();
        let loss = bt_loss(delta.as_tensor()).unwrap();
        let softplus = |x: f64| (1.0 + x.exp()).ln();
        let expected = f64::midpoint(softplus(-1.0), softplus(0.5));
        assert!((f64::from(loss.to_scalar::<f32>().unwrap()) - expected).abs() < 1e-6);
        let grads = loss.backward().unwrap();
        let g = grads.get(delta.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        let sigmoid = |x: f64| 1.0 / (1.0 + (-x).exp());
        let want = [-sigmoid(-1.0) / 2.0, -sigmoid(0.5) / 2.0];
        for (gi, wi) in g.iter().zip(want) {
            assert!((f64::from(*gi) - wi).abs() < 1e-6, "{g:?} vs {want:?}");
        }
    }
}
