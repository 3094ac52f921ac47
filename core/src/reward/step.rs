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

/// Rows (axis tokens and steps) a part of a reward batch holds at least, but for the last: the
/// parts depend on the batch alone, so a step gives the same bits on any number of threads. Not
/// `nn::parallel::PART_ROWS` (fixed-size rows cut anywhere): a reward part holds whole
/// variable-length items, since attention runs within an item, so its size is a lower bound.
const ITEM_PART_ROWS: usize = 256;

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
/// [`ITEM_PART_ROWS`] rows, and every comparison as (winner item, loser item).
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
            return Err(Error::Internal("a training batch needs at least one comparison"));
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
                    return Err(Error::episode(
                        ep.clone(),
                        format!("a mark at step {first} lies past it ({} tokens of {stride} steps)", lens[u]),
                    ));
                }
                marked.push((u, lo, hi));
            }
        }
        Ok(Self { parts, pairs, marked })
    }
}

/// `items` (episode, condition) packed into parts of whole items of at least [`ITEM_PART_ROWS`] rows
/// (the last part may hold fewer).
fn pack(cfg: &RewardConfig, seqs: &Sequences, items: &[(&str, &CondKey)], text: &TextTable) -> Result<Vec<Part>> {
    let width = seqs.width();
    if width != cfg.net.obs_dim {
        return Err(Error::model(
            "reward model",
            format!("it reads tokens of width {}, the episodes give {width}", cfg.net.obs_dim),
        ));
    }
    let mut parts: Vec<Part> = Vec::new();
    let mut rows = 0;
    for (u, (ep, cond)) in items.iter().enumerate() {
        let v = seqs.tokens.get(*ep).ok_or_else(|| Error::UnknownEpisode { id: (*ep).to_string() })?;
        if v.is_empty() || v.len() % width != 0 {
            return Err(Error::Invalid(format!("episode '{ep}' has no whole tokens of width {width}")));
        }
        if parts.is_empty() || rows >= ITEM_PART_ROWS {
            let cond = match cfg.net.conditioning {
                Conditioning::Text => Cond::Text(Vec::new()),
                Conditioning::Heads => Cond::Heads(Vec::new()),
            };
            parts.push(Part { first: u, lens: Vec::new(), obs: Vec::new(), cond });
            rows = 0;
        }
        let part = parts.last_mut().ok_or_else(|| Error::Internal("no part to pack into"))?;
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
mod tests;
