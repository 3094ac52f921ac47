//! Training data for the reward model: strided, normalised observation sequences per episode and
//! the (pair, axis) Bradley-Terry labels, split into train and validation by pair.

use std::collections::{BTreeMap, HashMap};

use candle_core::{Device, Tensor};

use crate::axes::{PolicyAxes, normalize};
use crate::data::{PairRecord, Project, Verdict};
use crate::rng::Rng;
use crate::{Error, Result};

/// Token width for `obs_dim`-D observations: observation, time feature, change since the last token.
pub fn token_width(obs_dim: usize) -> usize {
    2 * obs_dim + 1
}

/// Scale of the change features (changes between tokens are small next to unit-scale values).
const DELTA_GAIN: f32 = 4.0;

/// Time feature: every token carries (step - S/2) / (S/4) with S = this, about unit scale.
pub const TIME_SCALE_STEPS: f32 = 500.0;

/// The episode step each token of an episode of `len` steps shows: every `stride`-th
/// observation and the last one.
pub fn token_steps(len: usize, stride: usize) -> Vec<usize> {
    let mut steps: Vec<usize> = (0..=len).step_by(stride.max(1)).collect();
    if steps.last() != Some(&len) {
        steps.push(len);
    }
    steps
}

/// Strided observation tokens of every episode, normalised with dataset statistics. Each token
/// is an observation plus its scaled step index (see [`TIME_SCALE_STEPS`]); the last observation is always a
/// token, so the final token carries the episode's exact length.
pub struct Sequences {
    pub stride: usize,
    /// Observation size of the episodes; tokens are `obs_dim + 1` wide.
    pub obs_dim: usize,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// Episode id -> (n_tokens x obs_dim) normalised values.
    pub tokens: BTreeMap<String, Vec<f32>>,
}

impl Sequences {
    /// Loads every episode of the project; `mean`/`std` are computed unless given (a saved model's).
    pub fn load(project: &Project, stride: usize, stats: Option<(Vec<f32>, Vec<f32>)>) -> Result<Self> {
        Self::load_only(project, None, stride, stats)
    }

    /// Like [`Self::load`], but reads only the episodes in `only` (when given; the statistics of a
    /// subset would be wrong, so a trained model's `stats` are needed then).
    pub fn load_only(
        project: &Project,
        only: Option<&[&str]>,
        stride: usize,
        stats: Option<(Vec<f32>, Vec<f32>)>,
    ) -> Result<Self> {
        if only.is_some() && stats.is_none() {
            return Err(Error::Internal("loading a subset of episodes needs the model's normalisation"));
        }
        let stride = stride.max(1);
        let mut raw: BTreeMap<String, Vec<f32>> = BTreeMap::new();
        let mut obs_dim = 0;
        for m in project.episodes().iter().filter(|m| only.is_none_or(|ids| ids.contains(&m.id.as_str()))) {
            let ep = project.load_episode(&m.id)?;
            obs_dim = m.obs_dim;
            let mut t = Vec::new();
            let mut steps: Vec<usize> = (0..=m.len).step_by(stride).collect();
            if steps.last() != Some(&m.len) {
                steps.push(m.len);
            }
            for i in steps {
                t.extend_from_slice(ep.obs(i));
                t.push(i as f32);
            }
            raw.insert(m.id.clone(), t);
        }
        if raw.is_empty() {
            return Err(Error::NothingToTrain(format!("{}: the project has no episodes", project.root().display())));
        }
        let (mean, std) = match stats {
            Some((mu, sd)) => {
                if mu.len() != obs_dim {
                    return Err(Error::model(
                        "reward model",
                        format!("it expects {}-D observations, the project's episodes have {obs_dim}", mu.len()),
                    ));
                }
                (mu, sd)
            }
            None => moments(raw.values(), obs_dim),
        };
        Ok(Self::from_raw(stride, obs_dim, mean, std, raw))
    }

    /// The tokens of one episode in memory (a live run): `obs` holds `len + 1` observations of
    /// `obs_dim` values, normalised with a trained model's `mean`/`std`.
    pub fn from_observations(
        id: &str,
        obs: &[f32],
        obs_dim: usize,
        stride: usize,
        mean: Vec<f32>,
        std: Vec<f32>,
    ) -> Self {
        let stride = stride.max(1);
        let len = (obs.len() / obs_dim.max(1)).saturating_sub(1);
        let mut steps: Vec<usize> = (0..=len).step_by(stride).collect();
        if steps.last() != Some(&len) {
            steps.push(len);
        }
        let mut t = Vec::with_capacity(steps.len() * (obs_dim + 1));
        for i in steps {
            t.extend_from_slice(&obs[i * obs_dim..(i + 1) * obs_dim]);
            t.push(i as f32);
        }
        let raw = BTreeMap::from([(id.to_owned(), t)]);
        Self::from_raw(stride, obs_dim, mean, std, raw)
    }

    /// Normalises raw tokens (observation + step) and appends the change features.
    fn from_raw(stride: usize, obs_dim: usize, mean: Vec<f32>, std: Vec<f32>, raw: BTreeMap<String, Vec<f32>>) -> Self {
        let w = obs_dim + 1;
        let tokens = raw
            .into_iter()
            .map(|(id, mut v)| {
                for (k, x) in v.iter_mut().enumerate() {
                    let c = k % w;
                    *x = if c == obs_dim {
                        (*x - TIME_SCALE_STEPS / 2.0) / (TIME_SCALE_STEPS / 4.0)
                    } else {
                        (*x - mean[c]) / std[c]
                    };
                }
                // Append each token's change since the previous token (zero for the first), so
                // fast motion such as a fall is visible at the step it happens.
                let mut out = Vec::with_capacity(v.len() / w * token_width(obs_dim));
                let mut prev: Option<&[f32]> = None;
                for row in v.chunks_exact(w) {
                    out.extend_from_slice(row);
                    match prev {
                        Some(p) => {
                            out.extend(row[..obs_dim].iter().zip(&p[..obs_dim]).map(|(a, b)| (a - b) * DELTA_GAIN));
                        }
                        None => out.extend(std::iter::repeat_n(0.0, obs_dim)),
                    }
                    prev = Some(row);
                }
                (id, out)
            })
            .collect();
        Self { stride, obs_dim, mean, std, tokens }
    }

    /// Width of a token (observation plus the time feature).
    pub fn width(&self) -> usize {
        token_width(self.obs_dim)
    }

    /// Number of tokens of an episode.
    pub fn len_of(&self, id: &str) -> usize {
        self.tokens.get(id).map_or(0, |v| v.len() / self.width())
    }

    /// The episode step each token of an episode shows.
    pub fn token_steps(&self, len: usize) -> Vec<usize> {
        token_steps(len, self.stride)
    }

    /// A padded batch: (N, T_max, D) observations and a (N, T_max) validity mask.
    pub fn batch(&self, ids: &[&str], dev: &Device) -> Result<(Tensor, Tensor)> {
        let t_max = ids.iter().map(|id| self.len_of(id)).max().unwrap_or(1).max(1);
        let d = self.width();
        let mut obs = vec![0f32; ids.len() * t_max * d];
        let mut mask = vec![0f32; ids.len() * t_max];
        for (i, id) in ids.iter().enumerate() {
            let v = self.tokens.get(*id).ok_or_else(|| Error::UnknownEpisode { id: (*id).to_string() })?;
            let n = v.len() / d;
            obs[i * t_max * d..i * t_max * d + v.len()].copy_from_slice(v);
            mask[i * t_max..i * t_max + n].fill(1.0);
        }
        Ok((Tensor::from_vec(obs, (ids.len(), t_max, d), dev)?, Tensor::from_vec(mask, (ids.len(), t_max), dev)?))
    }
}

/// Per-dimension mean and std of the observation part of raw tokens (`d` observation values
/// followed by the step index).
fn moments<'a>(seqs: impl Iterator<Item = &'a Vec<f32>> + Clone, d: usize) -> (Vec<f32>, Vec<f32>) {
    let mut sum = vec![0f64; d];
    let mut sq = vec![0f64; d];
    let mut n = 0f64;
    for s in seqs {
        for row in s.chunks_exact(d + 1) {
            for (k, &x) in row[..d].iter().enumerate() {
                sum[k] += f64::from(x);
                sq[k] += f64::from(x) * f64::from(x);
            }
            n += 1.0;
        }
    }
    let mean: Vec<f32> = sum.iter().map(|s| (s / n.max(1.0)) as f32).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(q, &m)| ((q / n.max(1.0) - f64::from(m).powi(2)).max(0.0).sqrt() as f32).max(1e-3))
        .collect();
    (mean, std)
}

/// Which axis a label is about, as the model sees it.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CondKey {
    /// Normalised axis text (text mode).
    Text(String),
    /// Policy-axis index (heads mode).
    Axis(usize),
}

/// One Bradley-Terry comparison: `winner` beat `loser` along `cond`.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub pair: usize,
    pub winner: String,
    pub loser: String,
    pub cond: CondKey,
    /// The policy axis of the phrasing, for per-axis accuracy.
    pub axis: Option<usize>,
    /// An Equal verdict (winner and loser are then a and b): trained towards equal returns,
    /// left out of the accuracy.
    pub tie: bool,
    /// Where the annotator said it happened: (episode, first step, last step) per mark of the
    /// label (none for most labels).
    pub marks: Vec<(String, usize, usize)>,
}

/// Labels of a project split by pair.
pub struct LabelSet {
    pub train: Vec<Comparison>,
    pub val: Vec<Comparison>,
    pub n_train_pairs: usize,
    pub n_val_pairs: usize,
    /// Labels whose phrasing belongs to no policy axis (dropped in heads mode).
    pub unmapped: usize,
    pub equal: usize,
}

/// Validation pairs for P labelled pairs, after the reference code: min(max(P/10, min(100, P)), P/2).
pub fn n_validation(p: usize) -> usize {
    (p / 10).max(p.min(100)).min(p / 2)
}

/// Builds the comparisons. Equal verdicts are dropped (the paper's Eq. 1 has y in {0, 1}) unless
/// `ties`, which keeps them as comparisons with target 1/2 (the reference code's soft labels).
/// `heads` maps phrasings to axes.
pub fn build_labels(pairs: &[&PairRecord], axes: &PolicyAxes, heads: bool, ties: bool, seed: u64) -> Result<LabelSet> {
    if pairs.is_empty() {
        return Err(Error::NothingToTrain(
            "no labelled pairs: annotate some first (fpl annotate, or the workbench)".into(),
        ));
    }
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    let mut rng = Rng::derive(seed, 0x5711_7000);
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let n_val = n_validation(pairs.len());
    let val_set: std::collections::HashSet<usize> = order[..n_val].iter().copied().collect();
    let (mut train, mut val, mut unmapped, mut equal) = (Vec::new(), Vec::new(), 0, 0);
    for (pi, p) in pairs.iter().enumerate() {
        for l in &p.labels {
            let axis = axes.axis_of(&l.axis);
            let (winner, loser, tie) = match l.verdict {
                Verdict::A => (&p.a, &p.b, false),
                Verdict::B => (&p.b, &p.a, false),
                Verdict::Equal => {
                    equal += 1;
                    if !ties {
                        continue;
                    }
                    (&p.a, &p.b, true)
                }
            };
            let cond = if heads {
                let Some(a) = axis else {
                    unmapped += 1;
                    continue;
                };
                CondKey::Axis(a)
            } else {
                CondKey::Text(normalize(&l.axis))
            };
            let marks = l
                .marks
                .iter()
                .map(|m| {
                    let (first, last) = m.span();
                    (if m.side == crate::data::Side::A { p.a.clone() } else { p.b.clone() }, first, last)
                })
                .collect();
            let c = Comparison { pair: pi, winner: winner.clone(), loser: loser.clone(), cond, axis, tie, marks };
            if val_set.contains(&pi) { val.push(c) } else { train.push(c) }
        }
    }
    if train.is_empty() {
        return Err(Error::NothingToTrain(format!(
            "no usable training comparisons ({} pairs, {equal} Equal verdicts, {unmapped} phrasings outside the policy axes)",
            pairs.len()
        )));
    }
    Ok(LabelSet { train, val, n_train_pairs: pairs.len() - n_val, n_val_pairs: n_val, unmapped, equal })
}

/// A stable hash of the labelled data (FNV-1a over pair ids, episodes and verdicts).
pub fn data_hash(pairs: &[&PairRecord]) -> String {
    crate::data::fnv1a_hex(pairs.iter().flat_map(|p| {
        [p.id.as_str(), &p.a, &p.b]
            .into_iter()
            .chain(p.labels.iter().flat_map(|l| [l.axis.as_str(), l.verdict.as_str()]))
    }))
}

/// Text embeddings of conditioning texts, as a lookup for batches.
pub type TextTable = HashMap<String, Vec<f32>>;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::build_labels;
    use crate::axes::{Group, PolicyAxes};
    use crate::data::{AxisLabel, PairRecord, Verdict};

    fn pair(i: usize, peg: Verdict, speed: Verdict) -> PairRecord {
        let label = |axis: &str, verdict| AxisLabel { axis: axis.into(), verdict, seconds: 1.0, marks: Vec::new() };
        PairRecord {
            id: format!("p-{i}"),
            annotator: "a".into(),
            a: format!("e{i}"),
            b: format!("e{}", i + 1),
            started_unix_ms: 0,
            ended_unix_ms: 0,
            labels: vec![label("right peg", peg), label("speed", speed)],
            submission: String::new(),
            content: Vec::new(),
        }
    }

    /// Equal verdicts are counted and dropped, or kept as ties (a then b) with `ties`.
    #[test]
    fn equal_verdicts_are_dropped_or_kept_as_ties() {
        let axes = PolicyAxes {
            axes: ["right peg", "speed"]
                .iter()
                .map(|n| Group { name: (*n).into(), phrasings: vec![(*n).into()] })
                .collect(),
        };
        let pairs: Vec<PairRecord> = (0..20).map(|i| pair(i, Verdict::Equal, Verdict::B)).collect();
        let refs: Vec<&PairRecord> = pairs.iter().collect();
        let dropped = build_labels(&refs, &axes, true, false, 3).unwrap();
        let kept = build_labels(&refs, &axes, true, true, 3).unwrap();
        assert_eq!((dropped.equal, kept.equal), (20, 20));
        let all = |l: &super::LabelSet| l.train.iter().chain(&l.val).cloned().collect::<Vec<_>>();
        assert!(all(&dropped).iter().all(|c| !c.tie && c.axis == Some(1) && c.winner == format!("e{}", c.pair + 1)));
        let (ties, strict): (Vec<_>, Vec<_>) = all(&kept).into_iter().partition(|c| c.tie);
        assert_eq!((ties.len(), strict.len()), (20, 20));
        assert!(ties.iter().all(|c| c.axis == Some(0) && c.winner == format!("e{}", c.pair)));
        // The split is by pair and the same either way.
        assert_eq!(dropped.n_val_pairs, kept.n_val_pairs);
        assert_eq!(
            dropped.val.iter().map(|c| c.pair).collect::<Vec<_>>(),
            kept.val.iter().filter(|c| !c.tie).map(|c| c.pair).collect::<Vec<_>>()
        );
    }
}
