//! Multi-head scaled dot-product attention with a mask: softmax(q k^T / sqrt(hd) + mask) v for
//! every (sequence, head). Inputs q (query rows, d), k and v (key rows, d), each sequence's rows
//! consecutive; heads are consecutive column blocks of width hd = d / heads. The sequences are
//! all alike ([`Seqs::Equal`]: a decoder's action tokens and their conditioning tokens) or of
//! their own lengths, packed one after another without padding ([`Seqs::Packed`]: the reward
//! model's trajectories, self-attention). The projections around it are [`super::Linear`]s.
//!
//! Each (sequence, head) is one block: its probabilities are two small matrix products and a
//! masked softmax that stay in cache, kept for the backward pass.

use candle_core::{D, Tensor};

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;
use crate::matmul::{Mat, matmul};
use crate::nnutil::exp;

/// Which keys a query sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttnMask {
    /// Every key.
    Full,
    /// Keys j <= i (self-attention of a causal decoder).
    Causal,
    /// Keys j <= i + 1: a decoder's action i reading conditioning tokens [time, obs_1, .., obs_n]
    /// (the reference's memory mask, i >= j - 1).
    Memory,
    /// Key 0 (a sequence's leading condition token) always, and the keys 1..=i at most `window`
    /// steps back (None: all of them): the reward model's causal history.
    Prefixed { window: Option<usize> },
}

impl AttnMask {
    /// The keys (of `tk`) query `i` sees, as at most two ranges.
    fn ranges(self, i: usize, tk: usize) -> [std::ops::Range<usize>; 2] {
        let upto = |n: usize| [0..n.min(tk), 0..0];
        match self {
            Self::Full => upto(tk),
            Self::Causal => upto(i + 1),
            Self::Memory => upto(i + 2),
            Self::Prefixed { window } => {
                let lo = window.map_or(1, |w| i.saturating_sub(w)).max(1);
                [0..1.min(tk), lo.min(i + 1).min(tk)..(i + 1).min(tk)]
            }
        }
    }

    fn sees(self, i: usize, j: usize) -> bool {
        self.ranges(i, j + 1).iter().any(|r| r.contains(&j))
    }
}

/// How the rows of q, k and v divide into sequences.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Seqs {
    /// Every sequence has `tq` queries and `tk` keys; their number follows from q's rows.
    Equal { tq: usize, tk: usize },
    /// Self-attention over sequences of these lengths, one after another.
    Packed(Vec<usize>),
}

/// Attention of `heads` heads over the sequences `seqs`.
#[derive(Clone, Debug)]
pub struct Attention {
    pub heads: usize,
    pub seqs: Seqs,
    pub mask: AttnMask,
}

/// One sequence's rows: its first query row and count, its first key row and count.
#[derive(Clone, Copy)]
struct Span {
    q0: usize,
    tq: usize,
    k0: usize,
    tk: usize,
}

impl Attention {
    /// `n` sequences of `tq` queries and `tk` keys each (n from the input).
    pub fn equal(heads: usize, tq: usize, tk: usize, mask: AttnMask) -> Self {
        Self { heads, seqs: Seqs::Equal { tq, tk }, mask }
    }

    /// Self-attention over packed sequences of lengths `lens`.
    pub fn packed(heads: usize, lens: Vec<usize>, mask: AttnMask) -> Self {
        Self { heads, seqs: Seqs::Packed(lens), mask }
    }

    fn spans(&self, q_rows: usize) -> Vec<Span> {
        match &self.seqs {
            Seqs::Equal { tq, tk } => {
                (0..q_rows / (*tq).max(1)).map(|s| Span { q0: s * tq, tq: *tq, k0: s * tk, tk: *tk }).collect()
            }
            Seqs::Packed(lens) => {
                let mut at = 0;
                lens.iter()
                    .map(|&t| {
                        at += t;
                        Span { q0: at - t, tq: t, k0: at - t, tk: t }
                    })
                    .collect()
            }
        }
    }

    /// The probabilities (tq x tk) of one block from its q (tq x hd) and k (tk x hd).
    fn probs(&self, q: &[f32], k: &[f32], sp: Span, hd: usize) -> Vec<f32> {
        let mut p = vec![0f32; sp.tq * sp.tk];
        product(&mut p, Mat::new(q, sp.tq, hd), Mat::new(k, sp.tk, hd).t());
        let scale = 1.0 / (hd as f32).sqrt();
        for (i, row) in p.chunks_exact_mut(sp.tk.max(1)).enumerate() {
            let seen = self.mask.ranges(i, sp.tk);
            let max = seen.iter().flat_map(|r| &row[r.clone()]).fold(f32::NEG_INFINITY, |m, &x| m.max(x));
            let mut sum = 0f32;
            for r in &seen {
                let part = &mut row[r.clone()];
                for x in part.iter_mut() {
                    *x = exp((*x - max) * scale);
                }
                sum += part.iter().sum::<f32>();
            }
            let inv = if sum > 0.0 { 1.0 / sum } else { 0.0 };
            let mut at = 0;
            for r in &seen {
                row[at..r.start.max(at)].fill(0.0);
                row[r.clone()].iter_mut().for_each(|x| *x *= inv);
                at = at.max(r.end);
            }
            row[at..].fill(0.0);
        }
        p
    }
}

/// Blocks up to this many multiply-adds are computed with plain loops: gemm's dispatch and
/// packing would cost more than the arithmetic (a short text's heads in the sentence encoder).
const SMALL: usize = 4096;

/// dst = a b, the block's product, with plain loops when it is small.
fn product(dst: &mut [f32], a: Mat<'_>, b: Mat<'_>) {
    let ((m, k), (_, n)) = (a.dims(), b.dims());
    if m * k * n > SMALL {
        matmul(dst, false, a, b);
        return;
    }
    dst.fill(0.0);
    for i in 0..m {
        let row = &mut dst[i * n..(i + 1) * n];
        for kk in 0..k {
            let x = a.at(i, kk);
            for (j, o) in row.iter_mut().enumerate() {
                *o += x * b.at(kk, j);
            }
        }
    }
}

/// Columns col..col + n of rows `first..first + rows` of a matrix `width` wide, contiguous.
fn gather(src: &[f32], width: usize, first: usize, rows: usize, col: usize, n: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * n);
    for r in first..first + rows {
        out.extend_from_slice(&src[r * width + col..r * width + col + n]);
    }
    out
}

/// The inverse of [`gather`]: writes `block` (rows of `n`) from row `first`, column `col`.
fn scatter(dst: &mut [f32], width: usize, first: usize, col: usize, n: usize, block: &[f32]) {
    for (i, row) in block.chunks_exact(n.max(1)).enumerate() {
        let at = (first + i) * width + col;
        dst[at..at + n].copy_from_slice(row);
    }
}

impl Layer for Attention {
    fn forward(&self, _: &Params, xs: &[&Buf], train: bool) -> (Buf, Cache) {
        let (q, k, v) = (&xs[0].data, &xs[1].data, &xs[2].data);
        let d = xs[0].cols;
        let hd = d / self.heads.max(1);
        let mut y = vec![0f32; q.len()];
        let mut cache = Vec::new();
        for sp in self.spans(xs[0].rows()) {
            for h in 0..self.heads {
                let qb = gather(q, d, sp.q0, sp.tq, h * hd, hd);
                let kb = gather(k, d, sp.k0, sp.tk, h * hd, hd);
                let vb = gather(v, d, sp.k0, sp.tk, h * hd, hd);
                let p = self.probs(&qb, &kb, sp, hd);
                let mut o = vec![0f32; sp.tq * hd];
                product(&mut o, Mat::new(&p, sp.tq, sp.tk), Mat::new(&vb, sp.tk, hd));
                scatter(&mut y, d, sp.q0, h * hd, hd, &o);
                if train {
                    cache.push(p);
                }
            }
        }
        (Buf::new(y, d), cache)
    }

    /// Per block, with P the probabilities: dV = P^T dO, dP = dO V^T,
    /// dS = P (dP - rowsum(P dP)), dQ = dS K / sqrt(hd), dK = dS^T Q / sqrt(hd).
    fn backward(&self, b: Back<'_>) {
        let (q, k, v) = (&b.xs[0].data, &b.xs[1].data, &b.xs[2].data);
        let d = b.xs[0].cols;
        let hd = d / self.heads.max(1);
        let scale = 1.0 / (hd as f32).sqrt();
        let (mut dq, mut dk, mut dv) = (vec![0f32; q.len()], vec![0f32; k.len()], vec![0f32; v.len()]);
        for (s, sp) in self.spans(b.xs[0].rows()).into_iter().enumerate() {
            for h in 0..self.heads {
                let p = &b.cache[s * self.heads + h];
                let (tq, tk) = (sp.tq, sp.tk);
                let qb = gather(q, d, sp.q0, tq, h * hd, hd);
                let kb = gather(k, d, sp.k0, tk, h * hd, hd);
                let vb = gather(v, d, sp.k0, tk, h * hd, hd);
                let gb = gather(b.dy, d, sp.q0, tq, h * hd, hd);
                let mut block = vec![0f32; tk * hd];
                matmul(&mut block, false, Mat::new(p, tq, tk).t(), Mat::new(&gb, tq, hd));
                scatter(&mut dv, d, sp.k0, h * hd, hd, &block);
                let mut ds = vec![0f32; tq * tk];
                matmul(&mut ds, false, Mat::new(&gb, tq, hd), Mat::new(&vb, tk, hd).t());
                for (ds_row, p_row) in ds.chunks_exact_mut(tk.max(1)).zip(p.chunks_exact(tk.max(1))) {
                    // rowsum(dO O) as sum_j P_ij dP_ij: exactly dP where one key is visible.
                    let delta: f32 = ds_row.iter().zip(p_row).map(|(a, b)| a * b).sum();
                    for (x, pi) in ds_row.iter_mut().zip(p_row) {
                        *x = pi * (*x - delta) * scale;
                    }
                }
                let mut block = vec![0f32; tq * hd];
                matmul(&mut block, false, Mat::new(&ds, tq, tk), Mat::new(&kb, tk, hd));
                scatter(&mut dq, d, sp.q0, h * hd, hd, &block);
                let mut block = vec![0f32; tk * hd];
                matmul(&mut block, false, Mat::new(&ds, tq, tk).t(), Mat::new(&qb, tq, hd));
                scatter(&mut dk, d, sp.k0, h * hd, hd, &block);
            }
        }
        for ((slot, &need), g) in b.dx.iter_mut().zip(b.need).zip([dq, dk, dv]) {
            if need {
                add_grad(slot, g);
            }
        }
    }

    /// candle's composite attention, one sequence at a time.
    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let (q, k, v) = (xs[0], xs[1], xs[2]);
        let d = q.dim(1)?;
        let (h, hd) = (self.heads, d / self.heads);
        let mut outs = Vec::new();
        for sp in self.spans(q.dim(0)?) {
            let split = |x: &Tensor, first: usize, t: usize| -> Result<Tensor> {
                Ok(x.narrow(0, first, t)?.reshape((t, h, hd))?.transpose(0, 1)?.contiguous()?) // (H, t, hd)
            };
            let (qs, ks, vs) = (split(q, sp.q0, sp.tq)?, split(k, sp.k0, sp.tk)?, split(v, sp.k0, sp.tk)?);
            let s = (qs.matmul(&ks.transpose(1, 2)?.contiguous()?)? / (hd as f64).sqrt())?;
            let bias: Vec<f32> =
                (0..sp.tq * sp.tk).map(|x| if self.mask.sees(x / sp.tk, x % sp.tk) { 0.0 } else { -1e9 }).collect();
            let bias = Tensor::from_vec(bias, (sp.tq, sp.tk), q.device())?;
            let p = candle_nn::ops::softmax(&s.broadcast_add(&bias)?, D::Minus1)?;
            outs.push(p.matmul(&vs)?.transpose(0, 1)?.contiguous()?.reshape((sp.tq, d))?);
        }
        Ok(Tensor::cat(&outs, 0)?)
    }
}
