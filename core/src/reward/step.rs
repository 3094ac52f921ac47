//! The reward model's training step written out by hand on plain `f32` buffers: forward pass,
//! Bradley-Terry loss, backward pass and AdamW, the same arithmetic as the candle network of
//! `net.rs` under autograd (checked against it in the tests), without candle's per-op tensors.
//!
//! A batch is packed: each (episode, condition) item's rows (its axis token, then one row per
//! token) follow the previous item's, with no padding. Since a step sees only earlier steps, the
//! valid steps of a padded candle batch compute exactly these values. The return of an item is
//! phi_last - phi_first (the per-step increases summed, net.rs), so the read-out is needed at two
//! rows per item only.

use super::attention::{block_backward_with, block_forward};
use super::data::{Comparison, CondKey, Sequences, TextTable};
use super::model::{RewardConfig, RewardModel};
use super::net::{Conditioning, NetConfig, sinusoid_values};
use crate::matmul::{linear, linear_back};
use crate::nn::{AdamJob, AdamSettings, adamw_step};
use crate::nn::{layer_norm_back_rows as backward_rows, layer_norm_rows as forward_rows};
use crate::{Error, Result};

/// What selects the axis of each item.
enum Cond {
    /// (items, text_dim) text embeddings.
    Text(Vec<f32>),
    /// Policy-axis index per item.
    Heads(Vec<usize>),
}

/// The items of one half of a batch (the halves run on two threads when there are two).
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
    /// The two read-out rows of each item (its first and last token), for rows `offs`.
    fn readout_rows(&self, offs: &[usize]) -> Vec<[usize; 2]> {
        self.lens.iter().zip(offs).map(|(l, o)| [o + 1, o + l]).collect()
    }

    /// First row of each item and the total: item u holds rows offs[u] .. offs[u + 1].
    fn offsets(&self) -> Vec<usize> {
        let mut offs = Vec::with_capacity(self.lens.len() + 1);
        offs.push(0);
        for l in &self.lens {
            offs.push(offs.last().copied().unwrap_or(0) + 1 + l);
        }
        offs
    }
}

/// One batch of comparisons, packed: its unique (episode, condition) items in (at most) two
/// parts of about equal work, and every comparison as (winner item, loser item).
pub struct PackedBatch {
    parts: Vec<Part>,
    pairs: Vec<(usize, usize)>,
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
            pairs.push((ids[0], ids[1]));
        }
        let width = seqs.width();
        let mut tokens = Vec::with_capacity(items.len());
        for (ep, _) in &items {
            let v =
                seqs.tokens.get(*ep).ok_or_else(|| Error::Invalid(format!("episode '{ep}' is not in the project")))?;
            if v.is_empty() || v.len() % width != 0 {
                return Err(Error::Invalid(format!("episode '{ep}' has no whole tokens of width {width}")));
            }
            tokens.push(v.as_slice());
        }
        // Work per item: its rows through the dense layers, and their square in attention.
        let cost = |v: &[f32]| {
            let rows = 1 + v.len() / width;
            rows * (8 * cfg.net.d_model + rows)
        };
        let total: usize = tokens.iter().map(|v| cost(v)).sum();
        let mut acc = 0;
        let cut = tokens
            .iter()
            .position(|v| {
                acc += cost(v);
                2 * acc >= total
            })
            .map_or(items.len(), |i| i + 1);
        let mut parts = Vec::with_capacity(2);
        for range in [0..cut, cut..items.len()] {
            if range.is_empty() {
                continue;
            }
            let lens = tokens[range.clone()].iter().map(|v| v.len() / width).collect();
            let obs = tokens[range.clone()].concat();
            let cond = match cfg.net.conditioning {
                Conditioning::Text => {
                    let mut e = Vec::with_capacity(range.len() * cfg.net.text_dim);
                    for (_, c) in &items[range.clone()] {
                        e.extend_from_slice(cfg.embedding(c, text)?);
                    }
                    Cond::Text(e)
                }
                Conditioning::Heads => Cond::Heads(
                    items[range.clone()]
                        .iter()
                        .map(|(_, c)| match c {
                            CondKey::Axis(i) if *i < cfg.net.n_axes => Ok(*i),
                            CondKey::Axis(i) => Err(Error::Invalid(format!("no head for policy axis {i}"))),
                            CondKey::Text(t) => {
                                Err(Error::Invalid(format!("a heads model cannot score the free text '{t}'")))
                            }
                        })
                        .collect::<Result<_>>()?,
                ),
            };
            parts.push(Part { first: range.start, lens, obs, cond });
        }
        Ok(Self { parts, pairs })
    }

    /// Every item's return, in batch order, from each part's returns.
    fn returns<'a>(&self, per_part: impl Iterator<Item = &'a [f32]>) -> Vec<f32> {
        let mut r = vec![0f32; self.parts.iter().map(|p| p.lens.len()).sum()];
        for (p, pr) in self.parts.iter().zip(per_part) {
            r[p.first..p.first + pr.len()].copy_from_slice(pr);
        }
        r
    }
}

/// Indices (into the sorted weight names) of a weight and its bias.
#[derive(Clone, Copy)]
struct Pair {
    w: usize,
    b: usize,
}

struct BlockIds {
    ln1: Pair,
    qkv: Pair,
    proj: Pair,
    ln2: Pair,
    ff1: Pair,
    ff2: Pair,
}

/// Where every weight of the network lives.
struct Ids {
    obs_in: Pair,
    /// Text: text_in (weight, bias); heads: axis_tok (weight in both fields).
    cond_in: Pair,
    blocks: Vec<BlockIds>,
    ln_f: Pair,
    /// Text: text_head; heads: head_w (w) and head_b (b).
    head: Pair,
}

/// What the forward pass of a part keeps for the backward pass.
struct Forward {
    offs: Vec<usize>,
    caches: Vec<BlockCache>,
    /// The last block's output (rows, d).
    h: Vec<f32>,
    /// The final norm's output at each item's two read-out rows: (items, 2, d).
    z: Vec<f32>,
    /// Read-out weights and bias per item: (items, d + 1).
    wb: Vec<f32>,
    /// Each item's return.
    r: Vec<f32>,
}

/// What the forward pass keeps for the backward pass, per block.
struct BlockCache {
    h_in: Vec<f32>,
    a1: Vec<f32>,
    qkv: Vec<f32>,
    /// The attention probabilities of every (item, head) block, one after another.
    probs: Vec<Vec<f32>>,
    y: Vec<f32>,
    h_mid: Vec<f32>,
    a2: Vec<f32>,
    pre1: Vec<f32>,
}

/// The weights, in the `VarMap`'s names sorted, with their AdamW moments.
pub struct FastReward {
    cfg: NetConfig,
    names: Vec<String>,
    shapes: Vec<Vec<usize>>,
    params: Vec<Vec<f32>>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    step_t: i32,
    ids: Ids,
}

impl FastReward {
    /// Copies the model's current weights.
    pub fn new(model: &RewardModel) -> Result<Self> {
        let data = model.varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
        let mut names: Vec<String> = data.keys().cloned().collect();
        names.sort();
        let mut shapes = Vec::with_capacity(names.len());
        let mut params = Vec::with_capacity(names.len());
        for n in &names {
            let var = &data[n];
            shapes.push(var.dims().to_vec());
            params.push(var.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        drop(data);
        let cfg = model.config.net.clone();
        let find = |name: &str| -> Result<usize> {
            names
                .binary_search_by(|n| n.as_str().cmp(name))
                .map_err(|_| Error::Invalid(format!("reward weight {name} missing")))
        };
        let pair = |layer: &str| -> Result<Pair> {
            Ok(Pair { w: find(&format!("{layer}.weight"))?, b: find(&format!("{layer}.bias"))? })
        };
        let blocks = (0..cfg.n_layers)
            .map(|i| {
                let p = |l: &str| pair(&format!("block{i}.{l}"));
                Ok(BlockIds {
                    ln1: p("ln1")?,
                    qkv: p("qkv")?,
                    proj: p("proj")?,
                    ln2: p("ln2")?,
                    ff1: p("ff1")?,
                    ff2: p("ff2")?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let (cond_in, head) = match cfg.conditioning {
            Conditioning::Text => (pair("text_in")?, pair("text_head")?),
            Conditioning::Heads => {
                let tok = find("axis_tok.weight")?;
                (Pair { w: tok, b: tok }, Pair { w: find("head_w.weight")?, b: find("head_b.weight")? })
            }
        };
        let ids = Ids { obs_in: pair("obs_in")?, cond_in, blocks, ln_f: pair("ln_f")?, head };
        let m: Vec<Vec<f32>> = params.iter().map(|p| vec![0.0; p.len()]).collect();
        let v = m.clone();
        Ok(Self { cfg, names, shapes, params, m, v, step_t: 0, ids })
    }

    /// Writes the weights into the model's variables.
    pub fn write_to(&self, model: &RewardModel) -> Result<()> {
        let data = model.varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
        for ((n, shape), p) in self.names.iter().zip(&self.shapes).zip(&self.params) {
            let var = data.get(n).ok_or_else(|| Error::Invalid(format!("reward weight {n} missing")))?;
            var.set(&candle_core::Tensor::from_slice(p, shape.as_slice(), model.device())?)?;
        }
        Ok(())
    }

    fn p(&self, i: usize) -> &[f32] {
        &self.params[i]
    }

    /// The batch's BT loss (mean over comparisons of softplus(r_loser - r_winner)) and the
    /// gradient of every weight, in the order of the sorted names. The two parts of the batch
    /// run on two threads when there are two; their gradients are added.
    pub fn loss_and_grads(&self, b: &PackedBatch) -> (f32, Vec<Vec<f32>>) {
        let fwd = on_parts(&b.parts, &|p: &Part| self.forward(p));
        let r = b.returns(fwd.iter().map(|f| f.r.as_slice()));
        // BT loss: mean softplus(-delta); dL/d(delta) = -sigmoid(-delta) / C.
        let n_pairs = b.pairs.len().max(1) as f32;
        let (mut loss, mut dr) = (0f32, vec![0f32; r.len()]);
        for &(w, l) in &b.pairs {
            let neg = -(r[w] - r[l]);
            loss += neg.max(0.0) + (-neg.abs()).exp().ln_1p();
            let g = -1.0 / (1.0 + (-neg).exp()) / n_pairs;
            dr[w] += g;
            dr[l] -= g;
        }
        loss /= n_pairs;
        let jobs: Vec<(&Part, Forward)> = b.parts.iter().zip(fwd).collect();
        let mut parts =
            on_parts(&jobs, &|(p, f): &(&Part, Forward)| self.backward(p, f, &dr[p.first..p.first + p.lens.len()]));
        let mut grads = parts.remove(0);
        for g in parts {
            for (a, b) in grads.iter_mut().zip(&g) {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
            }
        }
        (loss, grads)
    }

    /// Each comparison's margin r_winner - r_loser under the current weights (forward passes only).
    pub fn margins(&self, b: &PackedBatch) -> Vec<f32> {
        let per_part = on_parts(&b.parts, &|p: &Part| self.forward(p).r);
        let r = b.returns(per_part.iter().map(Vec::as_slice));
        b.pairs.iter().map(|&(w, l)| r[w] - r[l]).collect()
    }

    /// The forward pass of one part, up to every item's return.
    fn forward(&self, b: &Part) -> Forward {
        let d = self.cfg.d_model;
        let ids = &self.ids;
        let n_items = b.lens.len();
        let offs = b.offsets();
        let rows = offs[n_items];
        let steps: usize = b.lens.iter().sum();
        let t_max = b.lens.iter().copied().max().unwrap_or(0);
        // The axis token of every item.
        let cond = match &b.cond {
            Cond::Text(e) => linear(self.p(ids.cond_in.w), self.p(ids.cond_in.b), e, n_items),
            Cond::Heads(idx) => idx.iter().flat_map(|&a| self.p(ids.cond_in.w)[a * d..(a + 1) * d].to_vec()).collect(),
        };
        let x = linear(self.p(ids.obs_in.w), self.p(ids.obs_in.b), &b.obs, steps);
        let pos = sinusoid_values(t_max, d);
        let mut h = vec![0f32; rows * d];
        let mut s0 = 0;
        for u in 0..n_items {
            let cu = &cond[u * d..(u + 1) * d];
            h[offs[u] * d..(offs[u] + 1) * d].copy_from_slice(cu);
            for i in 0..b.lens[u] {
                let (dst, src) = ((offs[u] + 1 + i) * d, (s0 + i) * d);
                for j in 0..d {
                    h[dst + j] = x[src + j] + pos[i * d + j] + cu[j];
                }
            }
            s0 += b.lens[u];
        }
        drop(x);
        let mut caches = Vec::with_capacity(ids.blocks.len());
        for blk in &ids.blocks {
            let mut a1 = vec![0f32; rows * d];
            forward_rows(&h, self.p(blk.ln1.w), self.p(blk.ln1.b), &mut a1);
            let qkv = linear(self.p(blk.qkv.w), self.p(blk.qkv.b), &a1, rows);
            let (y, probs) = self.attention(&qkv, &offs);
            let mut h_mid = linear(self.p(blk.proj.w), self.p(blk.proj.b), &y, rows);
            h_mid.iter_mut().zip(&h).for_each(|(o, x)| *o += x);
            let mut a2 = vec![0f32; rows * d];
            forward_rows(&h_mid, self.p(blk.ln2.w), self.p(blk.ln2.b), &mut a2);
            let pre1 = linear(self.p(blk.ff1.w), self.p(blk.ff1.b), &a2, rows);
            let act: Vec<f32> = pre1.iter().map(|v| v.max(0.0)).collect();
            let mut h_out = linear(self.p(blk.ff2.w), self.p(blk.ff2.b), &act, rows);
            h_out.iter_mut().zip(&h_mid).for_each(|(o, x)| *o += x);
            caches.push(BlockCache { h_in: std::mem::replace(&mut h, h_out), a1, qkv, probs, y, h_mid, a2, pre1 });
        }
        // Read-out weights and bias of every item: (items, d + 1).
        let wb = match &b.cond {
            Cond::Text(e) => linear(self.p(ids.head.w), self.p(ids.head.b), e, n_items),
            Cond::Heads(idx) => idx
                .iter()
                .flat_map(|&a| {
                    let mut r = self.p(ids.head.w)[a * d..(a + 1) * d].to_vec();
                    r.push(self.p(ids.head.b)[a]);
                    r
                })
                .collect(),
        };
        // The two read-out rows of each item (its first and last token) through the final norm.
        let readout_rows = b.readout_rows(&offs);
        let (lnf_w, lnf_b) = (self.p(ids.ln_f.w), self.p(ids.ln_f.b));
        let mut z = vec![0f32; n_items * 2 * d];
        for (u, rr) in readout_rows.iter().enumerate() {
            for (k, &r) in rr.iter().enumerate() {
                let at = (2 * u + k) * d;
                forward_rows(&h[r * d..(r + 1) * d], lnf_w, lnf_b, &mut z[at..at + d]);
            }
        }
        let phi = |u: usize, k: usize| -> f32 {
            let zr = &z[(2 * u + k) * d..(2 * u + k + 1) * d];
            zr.iter().zip(&wb[u * (d + 1)..u * (d + 1) + d]).map(|(a, w)| a * w).sum::<f32>() + wb[u * (d + 1) + d]
        };
        let r: Vec<f32> = (0..n_items).map(|u| phi(u, 1) - phi(u, 0)).collect();
        Forward { offs, caches, h, z, wb, r }
    }

    /// The backward pass of one part from the gradient `dr` of its items' returns.
    fn backward(&self, b: &Part, f: &Forward, dr: &[f32]) -> Vec<Vec<f32>> {
        let d = self.cfg.d_model;
        let ids = &self.ids;
        let n_items = b.lens.len();
        let Forward { offs, caches, h, z, wb, .. } = f;
        let rows = offs[n_items];
        let steps: usize = b.lens.iter().sum();
        let readout_rows = b.readout_rows(offs);
        let lnf_w = self.p(ids.ln_f.w);
        let mut grads: Vec<Vec<f32>> = self.params.iter().map(|p| vec![0.0; p.len()]).collect();
        let mut dh = vec![0f32; rows * d];
        let mut dwb = vec![0f32; n_items * (d + 1)];
        let (mut g_lnf_w, mut g_lnf_b) = (vec![0f32; d], vec![0f32; d]);
        let (mut dz, mut dx_row) = (vec![0f32; d], vec![0f32; d]);
        for (u, rr) in readout_rows.iter().enumerate() {
            for (k, &row) in rr.iter().enumerate() {
                let dphi = if k == 1 { dr[u] } else { -dr[u] };
                let zr = &z[(2 * u + k) * d..(2 * u + k + 1) * d];
                let wu = &wb[u * (d + 1)..u * (d + 1) + d];
                for j in 0..d {
                    dz[j] = dphi * wu[j];
                    dwb[u * (d + 1) + j] += dphi * zr[j];
                }
                dwb[u * (d + 1) + d] += dphi;
                backward_rows(&h[row * d..(row + 1) * d], lnf_w, &dz, &mut dx_row, &mut g_lnf_w, &mut g_lnf_b);
                dh[row * d..(row + 1) * d].iter_mut().zip(&dx_row).for_each(|(a, g)| *a += g);
            }
        }
        grads[ids.ln_f.w] = g_lnf_w;
        grads[ids.ln_f.b] = g_lnf_b;
        match &b.cond {
            Cond::Text(e) => {
                let (dw, db, _) = linear_back(self.p(ids.head.w), d + 1, &dwb, e, n_items, false);
                grads[ids.head.w] = dw;
                grads[ids.head.b] = db;
            }
            Cond::Heads(idx) => {
                for (u, &a) in idx.iter().enumerate() {
                    let src = &dwb[u * (d + 1)..(u + 1) * (d + 1)];
                    grads[ids.head.w][a * d..(a + 1) * d].iter_mut().zip(src).for_each(|(g, s)| *g += s);
                    grads[ids.head.b][a] += src[d];
                }
            }
        }
        for (blk, c) in ids.blocks.iter().zip(caches).rev() {
            let act: Vec<f32> = c.pre1.iter().map(|v| v.max(0.0)).collect();
            let (dw, db, dact) = linear_back(self.p(blk.ff2.w), d, &dh, &act, rows, true);
            grads[blk.ff2.w] = dw;
            grads[blk.ff2.b] = db;
            let mut dpre = dact.unwrap_or_default();
            dpre.iter_mut().zip(&c.pre1).for_each(|(g, p)| {
                if *p <= 0.0 {
                    *g = 0.0;
                }
            });
            let (dw, db, da2) = linear_back(self.p(blk.ff1.w), self.cfg.d_ff, &dpre, &c.a2, rows, true);
            grads[blk.ff1.w] = dw;
            grads[blk.ff1.b] = db;
            let mut dh_mid = dh;
            self.norm_back(&mut grads, blk.ln2, &c.h_mid, &da2.unwrap_or_default(), &mut dh_mid);
            let (dw, db, dy) = linear_back(self.p(blk.proj.w), d, &dh_mid, &c.y, rows, true);
            grads[blk.proj.w] = dw;
            grads[blk.proj.b] = db;
            let dqkv = self.attention_back(c, &dy.unwrap_or_default(), offs);
            let (dw, db, da1) = linear_back(self.p(blk.qkv.w), 3 * d, &dqkv, &c.a1, rows, true);
            grads[blk.qkv.w] = dw;
            grads[blk.qkv.b] = db;
            self.norm_back(&mut grads, blk.ln1, &c.h_in, &da1.unwrap_or_default(), &mut dh_mid);
            dh = dh_mid;
        }
        // Into the axis token and the step inputs (x + position + the axis token).
        let mut dcond = vec![0f32; n_items * d];
        let mut dx = Vec::with_capacity(steps * d);
        for u in 0..n_items {
            let dc = &mut dcond[u * d..(u + 1) * d];
            for r in offs[u]..offs[u + 1] {
                let row = &dh[r * d..(r + 1) * d];
                dc.iter_mut().zip(row).for_each(|(a, g)| *a += g);
                if r > offs[u] {
                    dx.extend_from_slice(row);
                }
            }
        }
        let (dw, db, _) = linear_back(self.p(ids.obs_in.w), d, &dx, &b.obs, steps, false);
        grads[ids.obs_in.w] = dw;
        grads[ids.obs_in.b] = db;
        match &b.cond {
            Cond::Text(e) => {
                let (dw, db, _) = linear_back(self.p(ids.cond_in.w), d, &dcond, e, n_items, false);
                grads[ids.cond_in.w] = dw;
                grads[ids.cond_in.b] = db;
            }
            Cond::Heads(idx) => {
                for (u, &a) in idx.iter().enumerate() {
                    let src = &dcond[u * d..(u + 1) * d];
                    grads[ids.cond_in.w][a * d..(a + 1) * d].iter_mut().zip(src).for_each(|(g, s)| *g += s);
                }
            }
        }
        grads
    }

    /// Adds the backward pass of layer norm `ln` (input `x`, output gradient `dy`) to `dx_acc`
    /// and its weight gradients to `grads`.
    fn norm_back(&self, grads: &mut [Vec<f32>], ln: Pair, x: &[f32], dy: &[f32], dx_acc: &mut [f32]) {
        let mut dx = vec![0f32; x.len()];
        let (mut dw, mut db) = (std::mem::take(&mut grads[ln.w]), std::mem::take(&mut grads[ln.b]));
        backward_rows(x, self.p(ln.w), dy, &mut dx, &mut dw, &mut db);
        grads[ln.w] = dw;
        grads[ln.b] = db;
        dx_acc.iter_mut().zip(&dx).for_each(|(a, g)| *a += g);
    }

    /// The (item, head) blocks of a batch with rows `offs`, and the rows each holds.
    fn jobs(&self, offs: &[usize]) -> Vec<(usize, usize)> {
        (0..offs.len() - 1).flat_map(|u| (0..self.cfg.n_heads).map(move |h| (u, h))).collect()
    }

    /// Masked attention over each item's rows: y (rows, d) from qkv (rows, 3d), and the
    /// probabilities of every (item, head) block.
    fn attention(&self, qkv: &[f32], offs: &[usize]) -> (Vec<f32>, Vec<Vec<f32>>) {
        let d = self.cfg.d_model;
        let hd = d / self.cfg.n_heads;
        let window = self.cfg.window;
        let jobs = self.jobs(offs);
        let outs: Vec<(Vec<f32>, Vec<f32>)> = jobs
            .iter()
            .map(|&(u, h)| {
                let rows = offs[u]..offs[u + 1];
                let t = rows.len();
                let q = gather(qkv, 3 * d, rows.clone(), h * hd, hd);
                let k = gather(qkv, 3 * d, rows.clone(), d + h * hd, hd);
                let v = gather(qkv, 3 * d, rows, 2 * d + h * hd, hd);
                let (mut o, mut p) = (vec![0f32; t * hd], vec![0f32; t * t]);
                block_forward(&q, &k, &v, t, window, &mut o, &mut p);
                (o, p)
            })
            .collect();
        let mut y = vec![0f32; offs[offs.len() - 1] * d];
        let mut probs = Vec::with_capacity(jobs.len());
        for (&(u, h), (o, p)) in jobs.iter().zip(outs) {
            scatter(&mut y, d, offs[u], h * hd, hd, &o);
            probs.push(p);
        }
        (y, probs)
    }

    /// The backward pass of [`Self::attention`] of block cache `c`: dqkv (rows, 3d) from dy (rows, d).
    fn attention_back(&self, c: &BlockCache, dy: &[f32], offs: &[usize]) -> Vec<f32> {
        let d = self.cfg.d_model;
        let hd = d / self.cfg.n_heads;
        let (qkv, y) = (&c.qkv, &c.y);
        let mut dqkv = vec![0f32; offs[offs.len() - 1] * 3 * d];
        for (&(u, h), p) in self.jobs(offs).iter().zip(&c.probs) {
            let rows = offs[u]..offs[u + 1];
            let t = rows.len();
            let q = gather(qkv, 3 * d, rows.clone(), h * hd, hd);
            let k = gather(qkv, 3 * d, rows.clone(), d + h * hd, hd);
            let v = gather(qkv, 3 * d, rows.clone(), 2 * d + h * hd, hd);
            let o = gather(y, d, rows.clone(), h * hd, hd);
            let g = gather(dy, d, rows, h * hd, hd);
            let mut out = vec![0f32; 3 * t * hd];
            let (dq, rest) = out.split_at_mut(t * hd);
            let (dk, dv) = rest.split_at_mut(t * hd);
            block_backward_with([&q, &k, &v, &o, &g], p, t, [dq, dk, dv]);
            let n = t * hd;
            for (part, col) in [(0, h * hd), (1, d + h * hd), (2, 2 * d + h * hd)] {
                scatter(&mut dqkv, 3 * d, offs[u], col, hd, &out[part * n..(part + 1) * n]);
            }
        }
        dqkv
    }

    /// One AdamW step (candle's `AdamW` with default betas and eps) at `lr` and `weight_decay`.
    pub fn adamw_step(&mut self, grads: &[Vec<f32>], lr: f64, weight_decay: f64) {
        self.step_t += 1;
        let a = AdamSettings { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay };
        let mut jobs: Vec<AdamJob<'_>> = self
            .params
            .iter_mut()
            .zip(grads)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            .map(|((p, g), (m, v))| AdamJob { p, g, m, v, e: None })
            .collect();
        adamw_step(&mut jobs, &a, lr, self.step_t, 1.0, 0.0);
    }
}

/// Columns col..col + n of rows `rows` of a row-major matrix `width` wide, as a contiguous block.
fn gather(src: &[f32], width: usize, rows: std::ops::Range<usize>, col: usize, n: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * n);
    for r in rows {
        out.extend_from_slice(&src[r * width + col..r * width + col + n]);
    }
    out
}

/// The inverse of [`gather`]: writes `block` (rows of `n`) at row `first`, column `col`.
fn scatter(dst: &mut [f32], width: usize, first: usize, col: usize, n: usize, block: &[f32]) {
    for (i, row) in block.chunks_exact(n).enumerate() {
        let at = (first + i) * width + col;
        dst[at..at + n].copy_from_slice(row);
    }
}

/// `f` of each of (at most two) parts, on two threads when there are two.
fn on_parts<P: Sync, R: Send>(parts: &[P], f: &(dyn Fn(&P) -> R + Sync)) -> Vec<R> {
    match parts {
        [a, b] if crate::matmul::threads() > 1 => {
            let (ra, rb) = crate::matmul::join(|| f(a), || f(b));
            vec![ra, rb]
        }
        _ => parts.iter().map(f).collect(),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use candle_core::Tensor;
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};

    use super::{FastReward, PackedBatch};
    use crate::reward::data::{Comparison, CondKey, Sequences, TextTable};
    use crate::reward::model::{RewardConfig, RewardModel};
    use crate::reward::net::{Conditioning, NetConfig};
    use crate::reward::train::{bt_loss, returns_for};
    use crate::rng::Rng;

    /// A small model and random sequences of different lengths.
    fn setup(conditioning: Conditioning, window: Option<usize>) -> (RewardModel, Sequences, TextTable) {
        let (obs_dim, text_dim) = (3, 6);
        let seqs_raw = Sequences {
            stride: 1,
            obs_dim,
            mean: vec![0.0; obs_dim],
            std: vec![1.0; obs_dim],
            tokens: BTreeMap::new(),
        };
        let width = seqs_raw.width();
        let mut rng = Rng::derive(7, 1);
        let mut seqs = seqs_raw;
        for (i, len) in [5usize, 9, 1, 7].iter().enumerate() {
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
            window,
        };
        let cfg = RewardConfig {
            net,
            stride: 1,
            axes: vec!["fast".into(), "gentle".into()],
            obs_mean: vec![0.0; obs_dim],
            obs_std: vec![1.0; obs_dim],
            axis_embeddings: vec![text["fast"].clone(), text["gentle"].clone()],
        };
        let model = RewardModel::new(cfg, 3).unwrap();
        // Non-trivial layer norms and biases, so their gradients are exercised.
        let data = model.varmap.data().lock().unwrap();
        for (name, var) in data.iter() {
            if name.contains("ln") || name.ends_with("bias") {
                let n = var.elem_count();
                let base = if name.ends_with("weight") { 1.0 } else { 0.0 };
                let v: Vec<f32> = (0..n).map(|_| base + rng.uniform(-0.3, 0.3) as f32).collect();
                var.set(&Tensor::from_vec(v, var.dims(), model.device()).unwrap()).unwrap();
            }
        }
        drop(data);
        (model, seqs, text)
    }

    fn comparisons(conditioning: Conditioning) -> Vec<Comparison> {
        let cond = |k: usize| match conditioning {
            Conditioning::Text => CondKey::Text(["fast", "gentle"][k].into()),
            Conditioning::Heads => CondKey::Axis(k),
        };
        let c = |w: &str, l: &str, k: usize| Comparison {
            pair: 0,
            winner: w.into(),
            loser: l.into(),
            cond: cond(k),
            axis: Some(k),
        };
        vec![c("e0", "e1", 0), c("e2", "e1", 1), c("e3", "e0", 0), c("e1", "e3", 1), c("e0", "e2", 1)]
    }

    /// Loss and every weight's gradient equal candle's autograd of the network in `net.rs`
    /// (padded batch, masked per-step increases summed, BT loss), in both conditioning modes,
    /// with and without an attention window, for sequences of 1 to 9 tokens.
    #[test]
    fn loss_and_gradients_match_candle_autograd() {
        for (conditioning, window) in
            [(Conditioning::Text, None), (Conditioning::Heads, None), (Conditioning::Text, Some(2))]
        {
            let (model, seqs, text) = setup(conditioning, window);
            let comps = comparisons(conditioning);
            let refs: Vec<&Comparison> = comps.iter().collect();
            let loss = bt_loss(&returns_for(&model, &seqs, &refs, &text).unwrap()).unwrap();
            let want = loss.to_scalar::<f32>().unwrap();
            let grads = loss.backward().unwrap();
            let fast = FastReward::new(&model).unwrap();
            let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
            let (got, g) = fast.loss_and_grads(&batch);
            assert!((got - want).abs() < 1e-5, "{conditioning:?} {window:?}: loss {got} vs {want}");
            let data = model.varmap.data().lock().unwrap();
            for (i, name) in fast.names.iter().enumerate() {
                let theirs =
                    grads.get(data[name].as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let scale = theirs.iter().fold(1e-3f32, |m, x| m.max(x.abs()));
                for (k, (a, b)) in g[i].iter().zip(&theirs).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-4 * scale + 1e-6,
                        "{conditioning:?} {window:?}: {name}[{k}]: ours {a} vs candle {b}"
                    );
                }
            }
        }
    }

    /// The two halves of a batch give the same loss and gradients, bit for bit, whether they run
    /// on two threads (outside any rayon task, on a machine with two cores) or one after the other
    /// (inside a rayon task, where the matrix products and halves run serially): the halves are
    /// fixed by work, not by threads, and are added in order.
    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let (model, seqs, text) = setup(Conditioning::Text, None);
        let comps = comparisons(Conditioning::Text);
        let refs: Vec<&Comparison> = comps.iter().collect();
        let fast = FastReward::new(&model).unwrap();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        assert_eq!(batch.parts.len(), 2, "the batch splits into two halves");
        let here = fast.loss_and_grads(&batch);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let serial = pool.install(|| fast.loss_and_grads(&batch));
        assert_eq!(here.0.to_bits(), serial.0.to_bits());
        assert_eq!(here.1, serial.1);
    }

    /// Three AdamW steps give candle's `AdamW` weights, and `write_to` puts them in the model.
    #[test]
    fn adamw_steps_match_candle_adamw() {
        let (model, seqs, text) = setup(Conditioning::Text, None);
        let comps = comparisons(Conditioning::Text);
        let refs: Vec<&Comparison> = comps.iter().collect();
        let (lr, wd) = (3e-3, 0.1);
        let mut fast = FastReward::new(&model).unwrap();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        for _ in 0..3 {
            let (_, g) = fast.loss_and_grads(&batch);
            fast.adamw_step(&g, lr, wd);
        }
        let mut opt =
            AdamW::new(model.varmap.all_vars(), ParamsAdamW { lr, weight_decay: wd, ..ParamsAdamW::default() })
                .unwrap();
        for _ in 0..3 {
            let loss = bt_loss(&returns_for(&model, &seqs, &refs, &text).unwrap()).unwrap();
            opt.backward_step(&loss).unwrap();
        }
        let data = model.varmap.data().lock().unwrap();
        let d = model.config.net.d_model;
        for (i, name) in fast.names.iter().enumerate() {
            let theirs = data[name].as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            for (k, (a, b)) in fast.params[i].iter().zip(&theirs).enumerate() {
                // The key bias adds the same amount to every score of a query, which softmax
                // ignores: its true gradient is 0, both sides hold rounding noise there, and
                // Adam's normalised step turns any noise into a full step of either sign.
                if name.ends_with("qkv.bias") && (d..2 * d).contains(&k) {
                    continue;
                }
                assert!((a - b).abs() < 1e-5, "{name}[{k}]: ours {a} vs candle {b}");
            }
        }
        drop(data);
        let loss_candle =
            bt_loss(&returns_for(&model, &seqs, &refs, &text).unwrap()).unwrap().to_scalar::<f32>().unwrap();
        let fresh = RewardModel::new(model.config.clone(), 11).unwrap();
        fast.write_to(&fresh).unwrap();
        let loss_written =
            bt_loss(&returns_for(&fresh, &seqs, &refs, &text).unwrap()).unwrap().to_scalar::<f32>().unwrap();
        assert!((loss_candle - loss_written).abs() < 1e-5, "{loss_candle} vs {loss_written}");
    }
}
