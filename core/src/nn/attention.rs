//! Multi-head scaled dot-product attention over sequences of equal length, with a mask:
//! softmax(q k^T / sqrt(hd) + mask) v for every (sequence, head). Inputs q (N * tq, d),
//! k and v (N * tk, d), each sequence's rows consecutive; heads are consecutive column blocks of
//! width hd = d / heads. The projections around it are [`super::Linear`] layers.

use candle_core::{D, Tensor};

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;
use crate::nnutil::{dot, exp};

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
}

impl AttnMask {
    fn sees(self, i: usize, j: usize) -> bool {
        match self {
            Self::Full => true,
            Self::Causal => j <= i,
            Self::Memory => j <= i + 1,
        }
    }
}

/// Attention of `heads` heads, `tq` queries and `tk` keys per sequence.
#[derive(Clone, Copy, Debug)]
pub struct Attention {
    pub heads: usize,
    pub tq: usize,
    pub tk: usize,
    pub mask: AttnMask,
}

/// Sizes of one call.
struct Dims {
    n: usize,
    d: usize,
    hd: usize,
}

impl Attention {
    fn dims(&self, q: &Buf) -> Dims {
        let d = q.cols;
        Dims { n: q.rows() / self.tq.max(1), d, hd: d / self.heads.max(1) }
    }

    /// The probabilities (tq x tk) of sequence `s`, head `h`.
    fn probs(&self, q: &[f32], k: &[f32], dm: &Dims, s: usize, h: usize) -> Vec<f32> {
        let scale = 1.0 / (dm.hd as f32).sqrt();
        let mut p = vec![0f32; self.tq * self.tk];
        for i in 0..self.tq {
            let qi = &q[(s * self.tq + i) * dm.d + h * dm.hd..][..dm.hd];
            let row = &mut p[i * self.tk..(i + 1) * self.tk];
            let mut max = f32::NEG_INFINITY;
            for (j, pj) in row.iter_mut().enumerate() {
                if self.mask.sees(i, j) {
                    *pj = dot(qi, &k[(s * self.tk + j) * dm.d + h * dm.hd..][..dm.hd]) * scale;
                    max = max.max(*pj);
                }
            }
            let mut sum = 0f32;
            for (j, pj) in row.iter_mut().enumerate() {
                *pj = if self.mask.sees(i, j) { exp(*pj - max) } else { 0.0 };
                sum += *pj;
            }
            let inv = 1.0 / sum;
            for x in row.iter_mut() {
                *x *= inv;
            }
        }
        p
    }
}

impl Layer for Attention {
    fn forward(&self, _: &Params, xs: &[&Buf], train: bool) -> (Buf, Cache) {
        let (q, k, v) = (&xs[0].data, &xs[1].data, &xs[2].data);
        let dm = self.dims(xs[0]);
        let mut y = vec![0f32; q.len()];
        let mut cache = Vec::new();
        for s in 0..dm.n {
            for h in 0..self.heads {
                let p = self.probs(q, k, &dm, s, h);
                for i in 0..self.tq {
                    let out = &mut y[(s * self.tq + i) * dm.d + h * dm.hd..][..dm.hd];
                    for (j, &pij) in p[i * self.tk..(i + 1) * self.tk].iter().enumerate() {
                        if pij != 0.0 {
                            let vj = &v[(s * self.tk + j) * dm.d + h * dm.hd..][..dm.hd];
                            out.iter_mut().zip(vj).for_each(|(o, x)| *o += pij * x);
                        }
                    }
                }
                if train {
                    cache.push(p);
                }
            }
        }
        (Buf::new(y, dm.d), cache)
    }

    /// With P the probabilities: dV = P^T dO, dP = dO V^T, dS = P (dP - rowsum(dP P)),
    /// dQ = dS K / sqrt(hd), dK = dS^T Q / sqrt(hd).
    fn backward(&self, b: Back<'_>) {
        let (q, k, v) = (&b.xs[0].data, &b.xs[1].data, &b.xs[2].data);
        let dm = self.dims(b.xs[0]);
        let scale = 1.0 / (dm.hd as f32).sqrt();
        let (mut dq, mut dk, mut dv) = (vec![0f32; q.len()], vec![0f32; k.len()], vec![0f32; v.len()]);
        let mut ds = vec![0f32; self.tk];
        for s in 0..dm.n {
            for h in 0..self.heads {
                let p = &b.cache[s * self.heads + h];
                for i in 0..self.tq {
                    let row_q = (s * self.tq + i) * dm.d + h * dm.hd;
                    let go = &b.dy[row_q..row_q + dm.hd];
                    let pi = &p[i * self.tk..(i + 1) * self.tk];
                    let mut acc = 0f32;
                    for (j, (&pij, dsj)) in pi.iter().zip(ds.iter_mut()).enumerate() {
                        let row_k = (s * self.tk + j) * dm.d + h * dm.hd;
                        if pij == 0.0 {
                            *dsj = 0.0;
                            continue;
                        }
                        dv[row_k..row_k + dm.hd].iter_mut().zip(go).for_each(|(d, g)| *d += pij * g);
                        *dsj = dot(go, &v[row_k..row_k + dm.hd]);
                        acc += pij * *dsj;
                    }
                    for (j, (&pij, dsj)) in pi.iter().zip(ds.iter_mut()).enumerate() {
                        if pij == 0.0 {
                            continue;
                        }
                        let g = pij * (*dsj - acc) * scale;
                        let row_k = (s * self.tk + j) * dm.d + h * dm.hd;
                        let (kj, qi) = (&k[row_k..row_k + dm.hd], &q[row_q..row_q + dm.hd]);
                        dq[row_q..row_q + dm.hd].iter_mut().zip(kj).for_each(|(d, x)| *d += g * x);
                        dk[row_k..row_k + dm.hd].iter_mut().zip(qi).for_each(|(d, x)| *d += g * x);
                    }
                }
            }
        }
        for ((slot, &need), g) in b.dx.iter_mut().zip(b.need).zip([dq, dk, dv]) {
            if need {
                add_grad(slot, g);
            }
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let (q, k, v) = (xs[0], xs[1], xs[2]);
        let d = q.dim(1)?;
        let (h, hd) = (self.heads, d / self.heads);
        let n = q.dim(0)? / self.tq;
        let split = |x: &Tensor, t: usize| -> Result<Tensor> {
            Ok(x.reshape((n, t, h, hd))?.transpose(1, 2)?.contiguous()?) // (N, H, t, hd)
        };
        let (q, k, v) = (split(q, self.tq)?, split(k, self.tk)?, split(v, self.tk)?);
        let s = (q.matmul(&k.transpose(2, 3)?.contiguous()?)? / (hd as f64).sqrt())?;
        let bias: Vec<f32> =
            (0..self.tq * self.tk).map(|x| if self.mask.sees(x / self.tk, x % self.tk) { 0.0 } else { -1e9 }).collect();
        let bias = Tensor::from_vec(bias, (self.tq, self.tk), q.device())?;
        let p = candle_nn::ops::softmax(&s.broadcast_add(&bias)?, D::Minus1)?;
        let o = p.matmul(&v)?; // (N, H, tq, hd)
        Ok(o.transpose(1, 2)?.contiguous()?.reshape((n * self.tq, d))?)
    }
}
