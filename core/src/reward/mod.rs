//! The reward model (paper Eq. 3): r(tau | l) = sum_i g(o_1..i, l), a causal transformer over the
//! strided observation history conditioned on the axis, trained with multi-axis Bradley-Terry on
//! every labelled (pair, axis); scores are standardised per axis over the project's episodes.

pub mod curves;
mod data;
pub mod folder;
mod model;
mod net;
mod paraphrase;
mod step;
mod train;

pub use data::{
    Comparison, CondKey, LabelSet, Sequences, TextTable, build_labels, data_hash, n_validation, token_steps,
};
#[cfg(feature = "encoder")]
pub use folder::embeddings;
pub use folder::{LoadedReward, RewardStats, Scores, cond_for, current_model, load, load_curves, model_dir};
pub use model::{RewardConfig, RewardModel};
pub use net::{Conditioning, NetConfig, Position, RewardNet, per_step};
pub use paraphrase::{PhrasingAccuracy, phrasing_accuracy};
pub use step::{PackedBatch, RewardTrainer};
pub use train::{EpochReport, TrainOutcome, TrainSettings, accuracy, train};

/// The mark term's default weight ([`RewardOptions::mark_weight`]). Chosen on dev seed 0's
/// Object Rearrangement project (300 handling-mix demos, 70 pairs, 30% of labels marked) among
/// 0.3, 1 and 3: mean held-out accuracy 0.88, 0.81, 0.75 (0.88 without marks), held-out peaks
/// within 10 steps of the event 94-100%, 90-100%, 72-100% (56-83% without) (RESULTS.md).
pub const MARK_WEIGHT: f64 = 0.3;

use crate::axes::{PolicyAxes, normalize};
use crate::data::{PreferenceStore, Project, now_unix_ms};
use crate::{Error, Result};

/// Everything `fpl reward train` can set.
#[derive(Clone, Debug)]
#[allow(clippy::struct_excessive_bools, reason = "independent training switches")]
pub struct RewardOptions {
    pub conditioning: Conditioning,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
    pub stride: usize,
    pub d_model: usize,
    pub n_layers: usize,
    /// The position code added to every token.
    pub position: Position,
    /// The axis as a token at the head of the sequence too (`NetConfig::axis_token`).
    pub axis_token: bool,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Weight of the mark term (`step::mark_term`): per marked episode of a label, minus the log
    /// of the share of its |g| within 10 steps of the mark, a swing there counted against it,
    /// averaged over a batch's marks.
    /// A project without marks trains the same whatever it is.
    pub mark_weight: f64,
    /// Train on Equal verdicts too, towards equal returns (soft label 1/2, as the reference
    /// code does); otherwise they are dropped.
    pub ties: bool,
    /// After choosing the epoch count on the train/validation split, train again from the same
    /// initial weights on every pair for that many epochs and keep those weights (the validation
    /// accuracy reported is the split run's).
    pub refit: bool,
    /// Keep the last epoch's weights (the reference code's) instead of the epoch with the best
    /// mean validation accuracy.
    pub keep_last: bool,
    /// The saved model's name (default `reward-<mode>-s<seed>`).
    pub name: Option<String>,
}

impl RewardOptions {
    /// The most epochs training reports: a refit trains again after the split run, for at most
    /// as many epochs.
    pub fn most_epochs(&self) -> usize {
        self.epochs * if self.refit { 2 } else { 1 }
    }
}

impl Default for RewardOptions {
    fn default() -> Self {
        Self {
            conditioning: Conditioning::Text,
            epochs: 60,
            batch: 16,
            lr: 2e-3,
            seed: 0,
            stride: 4,
            d_model: 64,
            n_layers: 2,
            position: Position::Slow16,
            axis_token: false,
            weight_decay: 0.1,
            mark_weight: MARK_WEIGHT,
            ties: false,
            refit: false,
            keep_last: false,
            name: None,
        }
    }
}

/// A trained and saved reward model with its training history.
pub struct TrainedReward {
    pub name: String,
    pub dir: std::path::PathBuf,
    pub outcome: TrainOutcome,
    pub stats: RewardStats,
    pub labels_train: usize,
    /// Validation comparisons the accuracy is measured on (ties are not).
    pub labels_val: usize,
    /// How many of the training comparisons are ties (Equal verdicts; 0 without `ties`).
    pub ties_train: usize,
    /// Ids of the pairs left out because an episode changed since it was judged.
    pub stale: Vec<String>,
}

/// The texts a text-mode model needs embeddings for: every label phrasing and every axis name.
pub fn needed_texts(project: &Project) -> Result<Vec<String>> {
    let store = PreferenceStore::open(&project.prefs_path())?;
    let mut t: Vec<String> =
        store.active_pairs().iter().flat_map(|p| p.labels.iter().map(|l| normalize(&l.axis))).collect();
    if let Some(l) = PolicyAxes::load(project.root())? {
        t.extend(l.names().into_iter().map(normalize));
    }
    t.sort();
    t.dedup();
    Ok(t)
}

/// Trains a reward model on the project's labels and saves it as the current model.
/// `embeddings` must hold every text of [`needed_texts`] in text mode.
pub fn train_project(
    project: &Project,
    opts: &RewardOptions,
    text: &TextTable,
    progress: &mut dyn FnMut(&EpochReport),
) -> Result<TrainedReward> {
    train_project_until(project, opts, text, &mut |r| {
        progress(r);
        true
    })
}

/// Refuses a mark past the end of its episode (or a span that ends before it starts), naming the
/// pair, the axis and the episode.
fn check_marks(project: &Project, pairs: &[&crate::data::PairRecord]) -> Result<()> {
    for p in pairs {
        for l in &p.labels {
            for m in &l.marks {
                let ep = if m.side == crate::data::Side::A { &p.a } else { &p.b };
                if let Some(problem) = m.problem(ep, project.episode_meta(ep).map_or(0, |e| e.len)) {
                    return Err(Error::bad_file(
                        project.prefs_path(),
                        format!("pair {}, axis '{}': {problem}", p.id, l.axis),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Like [`train_project`], but `progress` returns false to cancel: then nothing is saved, the
/// project's current model stays as it was, and the error says so.
pub fn train_project_until(
    project: &Project,
    opts: &RewardOptions,
    text: &TextTable,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<TrainedReward> {
    let axes = PolicyAxes::load(project.root())?
        .ok_or_else(|| Error::NoPolicyAxes { project: project.root().to_path_buf() })?;
    let store = PreferenceStore::open(&project.prefs_path())?;
    let (pairs, stale) = project.training_pairs(&store);
    let known: std::collections::HashSet<&str> = project.episodes().iter().map(|m| m.id.as_str()).collect();
    if let Some(problem) = store.unknown_episodes(&known).first() {
        return Err(Error::Invalid(problem.clone()));
    }
    check_marks(project, &pairs)?;
    let heads = opts.conditioning == Conditioning::Heads;
    let labels = build_labels(&pairs, &axes, heads, opts.ties, opts.seed)?;
    let seqs = Sequences::load(project, opts.stride, None)?;
    let axis_embeddings = if heads {
        Vec::new()
    } else {
        axes.names()
            .iter()
            .map(|n| {
                text.get(&normalize(n))
                    .cloned()
                    .ok_or_else(|| Error::model("reward model", format!("no embedding for axis '{n}'")))
            })
            .collect::<Result<Vec<_>>>()?
    };
    let config = RewardConfig {
        net: NetConfig {
            obs_dim: seqs.width(),
            d_model: opts.d_model,
            n_layers: opts.n_layers,
            n_heads: 4,
            d_ff: opts.d_model * 2,
            conditioning: opts.conditioning,
            n_axes: axes.axes.len(),
            text_dim: crate::axes::EMBED_DIM,
            window: None,
            position: opts.position,
            axis_token: opts.axis_token,
        },
        stride: seqs.stride,
        axes: axes.names().iter().map(|s| (*s).to_owned()).collect(),
        obs_mean: seqs.mean.clone(),
        obs_std: seqs.std.clone(),
        axis_embeddings,
    };
    let mut model = RewardModel::new(config, opts.seed)?;
    let settings = TrainSettings {
        epochs: opts.epochs,
        batch: opts.batch,
        lr: opts.lr,
        weight_decay: opts.weight_decay,
        seed: opts.seed,
        mark_weight: opts.mark_weight,
        keep_last: opts.keep_last,
    };
    // The refit starts again from these weights.
    let initial = opts.refit.then(|| model.params().clone());
    let mut outcome = train(&mut model, &seqs, &labels, text, &settings, progress)?;
    if outcome.cancelled {
        return Err(Error::Cancelled(format!("after epoch {} of {}", outcome.reports.len(), opts.epochs)));
    }
    let refit = initial.is_some() && !labels.val.is_empty();
    if let Some(initial) = initial.filter(|_| refit) {
        let every = LabelSet {
            train: labels.train.iter().chain(&labels.val).cloned().collect(),
            val: Vec::new(),
            n_train_pairs: pairs.len(),
            n_val_pairs: 0,
            unmapped: labels.unmapped,
            equal: labels.equal,
        };
        model.set_params(&initial)?;
        let again = TrainSettings { epochs: outcome.best_epoch, keep_last: true, ..settings };
        // The refit's epochs are reported after the split run's, without accuracies.
        let ran = outcome.reports.len();
        let mut report = |r: &EpochReport| progress(&EpochReport { epoch: ran + r.epoch, ..r.clone() });
        let refitted = train(&mut model, &seqs, &every, text, &again, &mut report)?;
        if refitted.cancelled {
            return Err(Error::Cancelled(format!("while refitting on all {} pairs", pairs.len())));
        }
        if let Some(s) = refitted.stopped {
            outcome.stopped = Some(format!("refitting on all {} pairs: {s}", pairs.len()));
        }
    }
    let (scores, mu_sigma, curves) = folder::score_all(&model, &seqs, text)?;
    let best = outcome.reports.iter().find(|r| r.epoch == outcome.best_epoch);
    let mode = if heads { "heads" } else { "text" };
    let stats = RewardStats {
        axes: model.config.axes.clone(),
        mu: mu_sigma[0].clone(),
        sigma: mu_sigma[1].clone(),
        data_hash: data_hash(&pairs),
        mode: mode.into(),
        best_epoch: outcome.best_epoch,
        val_acc: best.map(|r| r.val_acc.clone()).unwrap_or_default(),
        n_train_pairs: labels.n_train_pairs,
        n_val_pairs: labels.n_val_pairs,
        trained_unix_ms: now_unix_ms(),
        seed: opts.seed,
        ties: opts.ties,
        refit,
        keep_last: opts.keep_last,
    };
    let name = opts.name.clone().unwrap_or_else(|| format!("reward-{mode}-s{}", opts.seed));
    let dir = folder::save(project.root(), &name, &model, &stats, &scores, &curves)?;
    Ok(TrainedReward {
        name,
        dir,
        outcome,
        stats,
        labels_train: labels.train.len(),
        labels_val: labels.val.iter().filter(|c| !c.tie).count(),
        ties_train: labels.train.iter().filter(|c| c.tie).count(),
        stale,
    })
}
