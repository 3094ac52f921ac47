//! The reward model's training step on the layers of `crate::nn`: a batch of comparisons packed
//! into parts of whole items, each part's forward and backward pass on whichever thread is free,
//! their gradients added in part order, the Bradley-Terry loss, and AdamW.
//!
//! The return of an item is phi_last - phi_first when each step's reward is the increase of the
//! head's value (`net.rs`), so training reads the head at two rows per item only; when it is the
//! value itself, the return is the sum over every row.

use super::data::{Comparison, CondKey, Sequences, TextTable};
use super::model::{RewardConfig, RewardModel};
use super::net::{AxisIn, Conditioning, RewardInputs, RewardNet, position_values};
use crate::nn::{AdamSettings, AdamW, Grads, Params, Tape, parallel};
use crate::{Error, Result};

/// Rows (axis tokens and steps) a part of a batch holds at least, but for the last: the parts
/// depend on the batch alone, so a step gives the same bits on any number of threads.
const PART_ROWS: usize = 256;

/// What selects the axis of each item of a part.
enum Cond {
    /// (items, text_dim) text embeddings.
    Text(Vec<f32>),
    /// Policy-axis index per item.
    Heads(Vec<usize>),
}

/// Consecutive items of a batch, packed.
struct Part {
    /// Batch index of the part's first item.
    first: usize,
    /// Tokens per item.
    lens: Vec<usize>,
    /// Every item's tokens, one after another: (sum of lens, token width).
    obs: Vec<f32>,
    cond: Cond,
}

impl Part {
    /// The network's inputs on `tape`, read at `read`.
    fn inputs(&self, tape: &mut Tape<'_>, net: &RewardNet, read: Vec<(usize, usize)>) -> RewardInputs<crate::nn::Var> {
        let cfg = net.config();
        let d = cfg.d_model;
        let table = position_values(cfg.position, self.lens.iter().copied().max().unwrap_or(0), d);
        let pos: Vec<f32> = self.lens.iter().flat_map(|&l| &table[..l * d]).copied().collect();
        let axis = match &self.cond {
            Cond::Text(e) => AxisIn::Text(tape.input(e.clone(), cfg.text_dim)),
            Cond::Heads(idx) => AxisIn::Heads(idx.clone()),
        };
        RewardInputs {
            lens: self.lens.clone(),
            obs: tape.input(self.obs.clone(), cfg.obs_dim),
            pos: tape.input(pos, d),
            axis,
            read,
        }
    }

    /// The (item, token) pairs of `rows`: every item's first and last token, or all its tokens.
    fn read(&self, rows: Rows) -> Vec<(usize, usize)> {
        let lens = self.lens.iter().enumerate();
        match rows {
            Rows::Ends => lens.flat_map(|(u, &l)| [(u, 0), (u, l - 1)]).collect(),
            Rows::All => lens.flat_map(|(u, &l)| (0..l).map(move |t| (u, t))).collect(),
        }
    }

    /// Each item's return from the head values `phi` read at `rows`.
    fn returns(&self, phi: &[f32], rows: Rows) -> Vec<f32> {
        let mut at = 0;
        self.lens
            .iter()
            .map(|&l| {
                let n = if rows == Rows::Ends { 2 } else { l };
                let p = &phi[at..at + n];
                at += n;
                p[n - 1] - p[0]
            })
            .collect()
    }

    /// The gradient of the head values at `rows` from each item's return gradient `dr`.
    fn return_grads(&self, dr: &[f32], rows: Rows) -> Vec<f32> {
        let mut dphi = Vec::new();
        for (&l, &g) in self.lens.iter().zip(dr) {
            let n = if rows == Rows::Ends { 2 } else { l };
            let at = dphi.len();
            dphi.resize(at + n, 0.0);
            dphi[at] -= g;
            dphi[at + n - 1] += g;
        }
        dphi
    }
}

/// Which rows of each item a forward pass reads.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Rows {
    Ends,
    All,
}

/// Steps either side of a mark that count as "at" it (the localisation measure's window).
pub const MARK_WINDOW_STEPS: usize = 10;

/// Keeps the mark term finite when an item's g is all zeros.
const MARK_EPS: f32 = 1e-4;

/// The mark term of the loss: `scale` times, per mark (item `u` of `lens`, its tokens `lo..=hi`),
/// -ln((S_w + eps) / (D + eps)): S_w = sum |g_t| over the marked tokens, O = the same over the
/// item's other tokens, W = sum g_t over the marked tokens (their net change) and
/// D = O + 2 S_w - |W|; its gradient added into `dphi`. A single step at the mark gives
/// S_w = |W| and the share S_w / (S_w + O); a swing of opposite increments inside the window adds
/// as much to D as to S_w twice over, so it can never bring the share above 1/2. Tried first and
/// replaced: S_w / (S_w + O) alone (met by +/-50 swings inside the window) and |W| / (|W| + O)
/// (a barrier at W = 0 held whatever sign training started with: held-out accuracy fell to 0.1
/// on some axes).
fn mark_term(phi: &[f32], lens: &[usize], marks: &[(usize, usize, usize)], scale: f32, dphi: &mut [f32]) -> f32 {
    let starts: Vec<usize> = lens
        .iter()
        .scan(0, |at, &l| {
            let s = *at;
            *at += l;
            Some(s)
        })
        .collect();
    let mut loss = 0f32;
    for &(u, lo, hi) in marks {
        let (at, l) = (starts[u], lens[u]);
        let g = |t: usize| phi[at + t] - phi[at + t - 1];
        let inside = |t: usize| (lo..=hi).contains(&t);
        let (mut sw, mut w, mut o) = (0f32, 0f32, 0f32);
        for t in 1..l {
            if inside(t) {
                sw += g(t).abs();
                w += g(t);
            } else {
                o += g(t).abs();
            }
        }
        let (num, den) = (sw + MARK_EPS, o + 2.0 * sw - w.abs() + MARK_EPS);
        loss += scale * (den / num).ln();
        for t in 1..l {
            let sg = g(t).signum();
            let d = if inside(t) { (2.0 * sg - w.signum()) / den - sg / num } else { sg / den };
            if d == 0.0 {
                continue;
            }
            let d = scale * d;
            dphi[at + t] += d;
            dphi[at + t - 1] -= d;
        }
    }
    loss
}

/// One batch of comparisons, packed: its unique (episode, condition) items in parts of about
/// [`PART_ROWS`] rows, and every comparison as (winner item, loser item).
pub struct PackedBatch {
    parts: Vec<Part>,
    /// (winner item, loser item, target probability that the winner wins: 1, or 1/2 for a tie).
    pairs: Vec<(usize, usize, f32)>,
    /// The comparisons' marks: (item, first token, last token) of the tokens within
    /// [`MARK_WINDOW_STEPS`] of each.
    marked: Vec<(usize, usize, usize)>,
}

impl PackedBatch {
    /// The unique (episode, condition) items of `comps` and their comparisons.
    pub fn new(cfg: &RewardConfig, seqs: &Sequences, comps: &[&Comparison], text: &TextTable) -> Result<Self> {
        if comps.is_empty() {
            return Err(Error::Invalid("a training batch needs at least one comparison".into()));
        }
        let mut items: Vec<(&str, &CondKey)> = Vec::new();
        let mut index = std::collections::BTreeMap::new();
        let mut pairs = Vec::with_capacity(comps.len());
        for c in comps {
            let mut ids = [0usize; 2];
            for (slot, ep) in ids.iter_mut().zip([c.winner.as_str(), c.loser.as_str()]) {
                let key = (ep, &c.cond);
                *slot = *index.entry(key).or_insert_with(|| {
                    items.push(key);
                    items.len() - 1
                });
            }
            pairs.push((ids[0], ids[1], if c.tie { 0.5 } else { 1.0 }));
        }
        let parts = pack(cfg, seqs, &items, text)?;
        let lens: Vec<usize> = parts.iter().flat_map(|p| p.lens.iter().copied()).collect();
        let stride = seqs.stride.max(1);
        let mut marked = Vec::new();
        for c in comps {
            for (ep, first, last) in &c.marks {
                let Some(&u) = index.get(&(ep.as_str(), &c.cond)) else { continue };
                let lo = first.saturating_sub(MARK_WINDOW_STEPS).div_ceil(stride);
                let hi = ((last + MARK_WINDOW_STEPS) / stride).min(lens[u] - 1);
                if lo > hi {
                    return Err(Error::Invalid(format!(
                        "a mark at step {first} lies past episode '{ep}' ({} tokens of {stride} steps)",
                        lens[u]
                    )));
                }
                marked.push((u, lo, hi));
            }
        }
        Ok(Self { parts, pairs, marked })
    }
}

/// `items` (episode, condition) packed into parts of whole items of at least [`PART_ROWS`] rows
/// (the last part may hold fewer).
fn pack(cfg: &RewardConfig, seqs: &Sequences, items: &[(&str, &CondKey)], text: &TextTable) -> Result<Vec<Part>> {
    let width = seqs.width();
    if width != cfg.net.obs_dim {
        return Err(Error::Invalid(format!(
            "the reward model reads tokens of width {}, the episodes give {width}",
            cfg.net.obs_dim
        )));
    }
    let mut parts: Vec<Part> = Vec::new();
    let mut rows = 0;
    for (u, (ep, cond)) in items.iter().enumerate() {
        let v = seqs.tokens.get(*ep).ok_or_else(|| Error::Invalid(format!("episode '{ep}' is not in the project")))?;
        if v.is_empty() || v.len() % width != 0 {
            return Err(Error::Invalid(format!("episode '{ep}' has no whole tokens of width {width}")));
        }
        if parts.is_empty() || rows >= PART_ROWS {
            let cond = match cfg.net.conditioning {
                Conditioning::Text => Cond::Text(Vec::new()),
                Conditioning::Heads => Cond::Heads(Vec::new()),
            };
            parts.push(Part { first: u, lens: Vec::new(), obs: Vec::new(), cond });
            rows = 0;
        }
        let part = parts.last_mut().ok_or_else(|| Error::Invalid("no part to pack into".into()))?;
        part.lens.push(v.len() / width);
        part.obs.extend_from_slice(v);
        rows += 1 + v.len() / width;
        match &mut part.cond {
            Cond::Text(e) => e.extend_from_slice(cfg.embedding(cond, text)?),
            Cond::Heads(idx) => idx.push(cfg.head_of(cond)?),
        }
    }
    Ok(parts)
}

/// The BT loss with soft labels, mean over comparisons of y softplus(-d) + (1 - y) softplus(d)
/// with d = r_winner - r_loser and y the target (1, or 1/2 for a tie), and its gradient with
/// respect to each item's return (dL/dd = sigmoid(d) - y).
fn bt_loss(r: &[f32], pairs: &[(usize, usize, f32)]) -> (f32, Vec<f32>) {
    let softplus = |x: f32| x.max(0.0) + (-x.abs()).exp().ln_1p();
    let n = pairs.len().max(1) as f32;
    let (mut loss, mut dr) = (0f32, vec![0f32; r.len()]);
    for &(w, l, y) in pairs {
        let d = r[w] - r[l];
        loss += y * softplus(-d) + (1.0 - y) * softplus(d);
        let g = (1.0 / (1.0 + (-d).exp()) - y) / n;
        dr[w] += g;
        dr[l] -= g;
    }
    (loss / n, dr)
}

/// The optimiser state of one training run: the weights being trained and their AdamW moments.
pub struct RewardTrainer<'a> {
    net: &'a RewardNet,
    params: Params,
    adam: AdamW,
    /// Weight of the mark term (0: marks are not trained on).
    marks: f32,
}

impl<'a> RewardTrainer<'a> {
    /// Starts from the model's current weights; AdamW with candle's default betas and eps.
    pub fn new(model: &'a RewardModel, weight_decay: f64) -> Self {
        let params = model.params().clone();
        let settings = AdamSettings { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay };
        Self { net: model.net(), adam: AdamW::new(&params, settings, false), params, marks: 0.0 }
    }

    /// Adds `weight` times the mean over the batch's marks of the mark term ([`mark_term`]):
    /// each marked episode's per-step reward mass pulled into the window around its mark.
    pub fn with_marks(mut self, weight: f32) -> Self {
        self.marks = weight;
        self
    }

    /// The weights as trained so far.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The batch's BT loss and the gradient of every weight: every part's forward pass (kept
    /// on its tape), the loss that couples their returns, then every part's backward pass.
    pub fn loss_and_grads(&self, b: &PackedBatch) -> Result<(f32, Grads)> {
        let (net, params) = (self.net, &self.params);
        let marked = self.marks > 0.0 && !b.marked.is_empty();
        let rows = if marked { Rows::All } else { Rows::Ends };
        let forward = parallel::map(&b.parts, &|p: &Part| -> Result<(Tape<'_>, crate::nn::Var)> {
            let mut tape = Tape::new(params, true);
            let inputs = p.inputs(&mut tape, net, p.read(rows));
            let out = net.forward(&mut tape, &inputs)?;
            Ok((tape, out))
        });
        let forward = forward.into_iter().collect::<Result<Vec<_>>>()?;
        let r: Vec<f32> =
            b.parts.iter().zip(&forward).flat_map(|(p, (tape, out))| p.returns(&tape.value(*out).data, rows)).collect();
        let (mut loss, dr) = bt_loss(&r, &b.pairs);
        let mut dphis = Vec::with_capacity(b.parts.len());
        for (p, (tape, out)) in b.parts.iter().zip(&forward) {
            let mut dphi = p.return_grads(&dr[p.first..p.first + p.lens.len()], rows);
            if marked {
                let end = p.first + p.lens.len();
                let here: Vec<(usize, usize, usize)> = b
                    .marked
                    .iter()
                    .filter(|m| (p.first..end).contains(&m.0))
                    .map(|&(u, lo, hi)| (u - p.first, lo, hi))
                    .collect();
                let scale = self.marks / b.marked.len() as f32;
                loss += mark_term(&tape.value(*out).data, &p.lens, &here, scale, &mut dphi);
            }
            dphis.push(dphi);
        }
        let jobs: Vec<(&(Tape<'_>, crate::nn::Var), Vec<f32>)> = forward.iter().zip(dphis).collect();
        let grads = parallel::map(&jobs, &|((tape, out), dphi)| tape.backward(*out, dphi.clone()));
        Ok((loss, parallel::sum_in_order(grads)))
    }

    /// Each comparison's margin r_winner - r_loser under the current weights.
    pub fn margins(&self, b: &PackedBatch) -> Result<Vec<f32>> {
        margins(self.net, &self.params, b)
    }

    /// One AdamW step at `lr`.
    pub fn step(&mut self, grads: &Grads, lr: f64) {
        self.adam.step(&mut self.params, grads, lr, 1.0, 0.0);
    }
}

/// Each comparison's margin r_winner - r_loser under the weights `params` of `net`.
pub(super) fn margins(net: &RewardNet, params: &Params, b: &PackedBatch) -> Result<Vec<f32>> {
    let r = returns(net, params, b)?;
    Ok(b.pairs.iter().map(|&(w, l, _)| r[w] - r[l]).collect())
}

/// Every item's return in batch order (forward passes only, the parts on the current threads).
fn returns(net: &RewardNet, params: &Params, b: &PackedBatch) -> Result<Vec<f32>> {
    let rows = Rows::Ends;
    let per_part = parallel::map(&b.parts, &|p: &Part| -> Result<Vec<f32>> {
        let mut tape = Tape::new(params, false);
        let inputs = p.inputs(&mut tape, net, p.read(rows));
        let out = net.forward(&mut tape, &inputs)?;
        Ok(p.returns(&tape.value(out).data, rows))
    });
    let mut r = Vec::new();
    for pr in per_part {
        r.extend(pr?);
    }
    Ok(r)
}

/// Head values phi of every token of `items` (one vector per item), in parts on the current threads.
pub(super) fn head_values(
    model: &RewardModel,
    seqs: &Sequences,
    items: &[(&str, &CondKey)],
    text: &TextTable,
) -> Result<Vec<Vec<f32>>> {
    let parts = pack(&model.config, seqs, items, text)?;
    let (net, params) = (model.net(), model.params());
    let per_part = parallel::map(&parts, &|p: &Part| -> Result<Vec<Vec<f32>>> {
        let mut tape = Tape::new(params, false);
        let inputs = p.inputs(&mut tape, net, p.read(Rows::All));
        let out = net.forward(&mut tape, &inputs)?;
        let phi = &tape.value(out).data;
        let mut at = 0;
        Ok(p.lens
            .iter()
            .map(|&l| {
                at += l;
                phi[at - l..at].to_vec()
            })
            .collect())
    });
    let mut out = Vec::with_capacity(items.len());
    for p in per_part {
        out.extend(p?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::{PackedBatch, RewardTrainer, bt_loss, head_values};
    use crate::reward::data::{Comparison, CondKey, Sequences, TextTable};
    use crate::reward::model::{RewardConfig, RewardModel};
    use crate::reward::net::{Conditioning, NetConfig, Position};
    use crate::rng::Rng;

    /// A small model and random sequences of different lengths, enough rows for several parts.
    fn setup(conditioning: Conditioning) -> (RewardModel, Sequences, TextTable) {
        setup_net(conditioning, Position::Sinusoid, true)
    }

    fn setup_net(
        conditioning: Conditioning,
        position: Position,
        axis_token: bool,
    ) -> (RewardModel, Sequences, TextTable) {
        let (obs_dim, text_dim) = (3, 6);
        let mut seqs = Sequences {
            stride: 1,
            obs_dim,
            mean: vec![0.0; obs_dim],
            std: vec![1.0; obs_dim],
            tokens: BTreeMap::new(),
        };
        let width = seqs.width();
        let mut rng = Rng::derive(7, 1);
        for i in 0..12 {
            let len = 1 + rng.below(90);
            let v: Vec<f32> = (0..len * width).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
            seqs.tokens.insert(format!("e{i}"), v);
        }
        let mut text = TextTable::new();
        for t in ["fast", "gentle"] {
            let e: Vec<f32> = (0..text_dim).map(|_| rng.uniform(-0.5, 0.5) as f32).collect();
            text.insert(t.to_owned(), e);
        }
        let net = NetConfig {
            obs_dim: width,
            d_model: 8,
            n_layers: 2,
            n_heads: 2,
            d_ff: 12,
            conditioning,
            n_axes: 2,
            text_dim,
            window: None,
            position,
            axis_token,
        };
        let cfg = RewardConfig {
            net,
            stride: 1,
            axes: vec!["fast".into(), "gentle".into()],
            obs_mean: vec![0.0; obs_dim],
            obs_std: vec![1.0; obs_dim],
            axis_embeddings: vec![text["fast"].clone(), text["gentle"].clone()],
        };
        (RewardModel::new(cfg, 3).unwrap(), seqs, text)
    }

    fn comparisons(conditioning: Conditioning) -> Vec<Comparison> {
        let cond = |k: usize| match conditioning {
            Conditioning::Text => CondKey::Text(["fast", "gentle"][k].into()),
            Conditioning::Heads => CondKey::Axis(k),
        };
        (0..12)
            .map(|i| Comparison {
                pair: i,
                winner: format!("e{i}"),
                loser: format!("e{}", (i * 5 + 3) % 12),
                cond: cond(i % 2),
                axis: Some(i % 2),
                tie: i % 4 == 1,
                marks: Vec::new(),
            })
            .collect()
    }

    /// How much `g` wiggles: the sum of its second differences over the sum of its values
    /// (0 for a straight line; about 1 for the sinusoids' ripple here, 0.05 for the slow code).
    fn roughness(g: &[f32]) -> f32 {
        let bend: f32 = g.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).sum();
        bend / g.iter().map(|v| v.abs()).sum::<f32>().max(1e-12)
    }

    /// An episode whose tokens never change, scored by an untrained model: under each task's
    /// default code g is smooth (after the first few tokens, where attention still spreads over
    /// a short prefix); under the transformer's usual sinusoids it carries their ripple (a period
    /// of about 6 tokens), which is what the check guards against.
    #[test]
    fn an_episode_that_does_not_change_gets_a_smooth_g() {
        use crate::data::TaskKind;
        let tasks = [TaskKind::BimodalSquare, TaskKind::ObjectRearrangement, TaskKind::Dataset];
        let mut nets: Vec<(String, Position, bool, bool)> = tasks
            .into_iter()
            .map(|t| {
                let r = crate::methods::task_settings(t).unwrap().reward;
                (t.name().to_owned(), r.position, r.axis_token, true)
            })
            .collect();
        nets.push(("the usual sinusoids".into(), Position::Sinusoid, true, false));
        for (what, position, axis_token, smooth) in nets {
            let (model, mut seqs, text) = setup_net(Conditioning::Text, position, axis_token);
            let token: Vec<f32> = (0..seqs.width()).map(|i| 0.3 - 0.1 * i as f32).collect();
            seqs.tokens.insert("still".into(), token.repeat(100));
            let cond = CondKey::Text("fast".into());
            let phi = head_values(&model, &seqs, &[("still", &cond)], &text).unwrap().remove(0);
            let g: Vec<f32> = phi.windows(2).skip(5).map(|w| w[1] - w[0]).collect();
            let r = roughness(&g);
            if smooth {
                assert!(r < 0.15, "{what} ({position:?}, axis token {axis_token}): g wiggles (roughness {r}): {g:?}");
            } else {
                assert!(r > 0.5, "{what}: the ripple this test guards against is gone? roughness {r}");
            }
        }
    }

    /// The mark term on two items by hand: increments of [0, 2, 1, 3] are g = 2, -1, 2; tokens
    /// 1..=2 hold S_w = 3 with a net W = 1, the rest O = 2, so D = 2 + 6 - 1 = 7 and the term is
    /// ln(7 / 3) (eps aside). dL/dg_t = (2 sign(g_t) - sign(W)) / D - sign(g_t) / S_w inside
    /// (-4/21, -2/21), sign(g_t) / D outside (3/21), chained to phi (dphi_t += d_t,
    /// dphi_(t-1) -= d_t): 4/21, -2/21, -5/21, 3/21. The second item is unmarked and gets nothing.
    #[test]
    fn mark_term_value_and_gradient() {
        let phi = [0.0, 2.0, 1.0, 3.0, 7.0, 7.5];
        let mut dphi = vec![0f32; 6];
        let loss = super::mark_term(&phi, &[4, 2], &[(0, 1, 2)], 1.0, &mut dphi);
        assert!((loss - (7f32 / 3.0).ln()).abs() < 1e-3, "{loss}");
        let want = [4.0 / 21.0, -2.0 / 21.0, -5.0 / 21.0, 3.0 / 21.0, 0.0, 0.0];
        for (g, w) in dphi.iter().zip(want) {
            assert!((g - w).abs() < 1e-3, "{dphi:?} vs {want:?}");
        }
    }

    /// The training step's gradient (with and without marks) against central differences of its loss, on the read-out bias and a few
    /// other weights.
    #[test]
    fn step_gradients_match_finite_differences() {
        fn trainer(m: &RewardModel, marks: f32) -> RewardTrainer<'_> {
            RewardTrainer::new(m, 0.0).with_marks(marks)
        }
        for marks in [0.0, 0.7] {
            let (model, seqs, text) = setup(Conditioning::Heads);
            let mut comps = comparisons(Conditioning::Heads);
            for c in comps.iter_mut().step_by(3) {
                c.marks = vec![(c.winner.clone(), 20, 20), (c.loser.clone(), 5, 12)];
            }
            let refs: Vec<&Comparison> = comps.iter().collect();
            let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
            let (_, grads) = trainer(&model, marks).loss_and_grads(&batch).unwrap();
            let mut rng = Rng::new(5);
            for _ in 0..12 {
                let t = rng.below(grads.len());
                let k = rng.below(grads[t].len());
                let loss_at = |delta: f32| {
                    let mut m = model.params().clone();
                    m.values_mut()[t][k] += delta;
                    let mut shifted = RewardModel::new(model.config.clone(), 0).unwrap();
                    shifted.set_params(&m).unwrap();
                    trainer(&shifted, marks).loss_and_grads(&batch).unwrap().0
                };
                // Small enough not to cross a ReLU's kink on these sums over every step.
                let h = 1e-3;
                let fd = (loss_at(h) - loss_at(-h)) / (2.0 * h);
                let g = grads[t][k];
                assert!((fd - g).abs() < 2e-3 + 0.05 * g.abs(), "marks {marks}: weight {t}[{k}]: {g} vs {fd}");
            }
        }
    }

    /// Two comparisons with margins 1.0 and -0.5: L = (softplus(-1) + softplus(0.5)) / 2 and
    /// dL/dr = -sigmoid(-delta) / 2 on the winner (the opposite on the loser), by hand; a tie
    /// with margin 0.5: L = (softplus(-0.5) + softplus(0.5)) / 2, dL/dr = sigmoid(0.5) - 1/2.
    #[test]
    fn bt_loss_value_and_gradient_match_the_hand_computation() {
        let (loss, dr) = bt_loss(&[1.0, 0.0, 0.0, 0.5], &[(0, 1, 1.0), (2, 3, 1.0)]);
        let softplus = |x: f64| (1.0 + x.exp()).ln();
        let sigmoid = |x: f64| 1.0 / (1.0 + (-x).exp());
        assert!((f64::from(loss) - f64::midpoint(softplus(-1.0), softplus(0.5))).abs() < 1e-6);
        let want = [-sigmoid(-1.0) / 2.0, sigmoid(-1.0) / 2.0, -sigmoid(0.5) / 2.0, sigmoid(0.5) / 2.0];
        for (g, w) in dr.iter().zip(want) {
            assert!((f64::from(*g) - w).abs() < 1e-6, "{dr:?} vs {want:?}");
        }
        let (loss, dr) = bt_loss(&[0.5, 0.0], &[(0, 1, 0.5)]);
        assert!((f64::from(loss) - f64::midpoint(softplus(-0.5), softplus(0.5))).abs() < 1e-6);
        let g = sigmoid(0.5) - 0.5;
        assert!((f64::from(dr[0]) - g).abs() < 1e-6 && (f64::from(dr[1]) + g).abs() < 1e-6, "{dr:?}");
        // An equal pair at equal returns is at the tie's optimum.
        assert!(bt_loss(&[0.3, 0.3], &[(0, 1, 0.5)]).1.iter().all(|g| g.abs() < 1e-7));
    }

    /// A batch of several parts gives the same loss and gradients, bit for bit, on 1, 2, 3, 4
    /// and 8 threads, in both conditioning modes.
    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        for conditioning in [Conditioning::Text, Conditioning::Heads] {
            let (model, seqs, text) = setup(conditioning);
            let comps = comparisons(conditioning);
            let refs: Vec<&Comparison> = comps.iter().collect();
            let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
            assert!(batch.parts.len() >= 3, "the batch splits into several parts");
            let trainer = RewardTrainer::new(&model, 0.1);
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| trainer.loss_and_grads(&batch).unwrap())
            };
            let one = run(1);
            for threads in [2, 3, 4, 8] {
                let other = run(threads);
                assert_eq!(one.0.to_bits(), other.0.to_bits(), "{conditioning:?}: loss on {threads} threads");
                assert_eq!(one.1, other.1, "{conditioning:?}: gradients on {threads} threads");
            }
        }
    }

    /// The returns training reads (phi at two rows per item or at all of them, items packed into
    /// parts) equal the per-step curves scoring reads, summed: phi_T - phi_1.
    #[test]
    fn training_returns_equal_the_scored_curves() {
        let (model, seqs, text) = setup(Conditioning::Text);
        let comps = comparisons(Conditioning::Text);
        let refs: Vec<&Comparison> = comps.iter().collect();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        let margins = RewardTrainer::new(&model, 0.0).margins(&batch).unwrap();
        for (c, m) in comps.iter().zip(margins) {
            let curves = model.curves(&seqs, &[&c.winner, &c.loser], &c.cond, &text).unwrap();
            let phi = head_values(&model, &seqs, &[(c.winner.as_str(), &c.cond)], &text).unwrap().remove(0);
            let want = phi[phi.len() - 1] - phi[0];
            assert!((curves[0].1 - want).abs() < 1e-4, "curve sum {} vs {want}", curves[0].1);
            let d = curves[0].1 - curves[1].1;
            assert!((d - m).abs() < 1e-4, "{d} vs {m}");
        }
    }

    /// Steps of AdamW lower the loss of a fixed batch.
    #[test]
    fn adamw_steps_lower_the_loss() {
        let (model, seqs, text) = setup(Conditioning::Heads);
        let comps = comparisons(Conditioning::Heads);
        let refs: Vec<&Comparison> = comps.iter().collect();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        let mut trainer = RewardTrainer::new(&model, 0.1);
        let first = trainer.loss_and_grads(&batch).unwrap().0;
        for _ in 0..30 {
            let (_, g) = trainer.loss_and_grads(&batch).unwrap();
            trainer.step(&g, 3e-3);
        }
        let last = trainer.loss_and_grads(&batch).unwrap().0;
        assert!(last < 0.5 * first, "loss {first} -> {last}");
    }

    /// A learning rate that overflows the weights in the first step: the loss that step saw was
    /// finite, but no epoch's weights are kept, and training says why instead of saving NaNs.
    #[test]
    fn non_finite_weights_never_become_the_best_checkpoint() {
        use crate::reward::data::LabelSet;
        use crate::reward::train::{TrainSettings, train};
        let (mut model, seqs, text) = setup(Conditioning::Text);
        let comps = comparisons(Conditioning::Text);
        let labels =
            LabelSet { train: comps, val: Vec::new(), n_train_pairs: 12, n_val_pairs: 0, unmapped: 0, equal: 0 };
        let s = TrainSettings {
            epochs: 3,
            batch: 64,
            lr: 1e39,
            weight_decay: 0.0,
            seed: 1,
            mark_weight: 0.0,
            keep_last: false,
        };
        let before = model.params().values().to_vec();
        let err = train(&mut model, &seqs, &labels, &text, &s, &mut |_| true).unwrap_err().to_string();
        assert!(err.contains("non-finite"), "{err}");
        assert_eq!(model.params().values(), before.as_slice(), "the model keeps its weights");
    }
}
