//! Masked attention of the reward model as one candle op with its own backward pass:
//! softmax(q k^T / sqrt(hd) + mask) v for every (sequence, head), the mask being the model's
//! (query i sees key j when j <= i, within the window, and always the axis token j = 0).
//!
//! candle's composite version (matmul, scale, mask add, softmax, matmul, and their backward
//! passes) made about a dozen full (N, H, T, T) tensors per layer and step, and their allocation
//! and page faults took most of a training step. Here each (sequence, head) is a T x T block that
//! stays in cache; the backward pass recomputes the block's probabilities instead of storing them.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use crate::matmul::{Mat, matmul};
use crate::nnutil::{contiguous_f32, exp};

/// The op's name in errors.
const OP: &str = "masked attention";

/// The attention op for a model whose queries see `window` earlier steps (None: all).
pub struct MaskedAttention {
    pub window: Option<usize>,
}

/// Whether query `i` may see key `j` (0 is the axis token, always visible): the rule
/// `softmax_rows` implements with ranges.
#[cfg(test)]
fn visible(i: usize, j: usize, window: Option<usize>) -> bool {
    j <= i && (j == 0 || window.is_none_or(|w| i - j <= w))
}

/// Sizes of one call: `blocks` = sequences x heads, each `t` x `hd`.
#[derive(Clone, Copy)]
struct Dims {
    blocks: usize,
    t: usize,
    hd: usize,
}

impl Dims {
    fn of(shape: &Shape) -> candle_core::Result<Self> {
        let (n, h, t, hd) = shape.dims4()?;
        if t == 0 || hd == 0 {
            candle_core::bail!("{OP}: empty sequence or head width in {shape:?}");
        }
        Ok(Self { blocks: n * h, t, hd })
    }

    fn block(&self) -> usize {
        self.t * self.hd
    }
}

/// Row-wise masked softmax of the scores `s` (t x t) times `scale` (> 0), in place; masked entries
/// become 0. Row i sees key 0 and the keys lo..=i, lo = max(1, i - window), so the loops run over
/// those ranges.
fn softmax_rows(s: &mut [f32], t: usize, window: Option<usize>, scale: f32) {
    for (i, row) in s.chunks_mut(t).enumerate() {
        let lo = window.map_or(1, |w| i.saturating_sub(w)).max(1);
        let (first, rest) = row.split_at_mut(1);
        let (gap, rest) = rest.split_at_mut(lo.min(t) - 1);
        let (seen, after) = rest.split_at_mut((i + 1).saturating_sub(lo));
        let max = seen.iter().fold(first[0], |m, &x| m.max(x));
        first[0] = exp((first[0] - max) * scale);
        for x in seen.iter_mut() {
            *x = exp((*x - max) * scale);
        }
        let inv = 1.0 / (first[0] + seen.iter().sum::<f32>());
        first[0] *= inv;
        for x in seen.iter_mut() {
            *x *= inv;
        }
        gap.fill(0.0);
        after.fill(0.0);
    }
}

/// The output o (t x hd) of one (sequence, head) block from its q, k and v (t x hd each), and
/// its probabilities into `p` (t x t).
pub(super) fn block_forward(
    q: &[f32],
    k: &[f32],
    v: &[f32],
    t: usize,
    window: Option<usize>,
    o: &mut [f32],
    p: &mut [f32],
) {
    let d = Dims { blocks: 1, t, hd: q.len() / t };
    probabilities(p, q, k, d, window);
    matmul(o, false, Mat::new(p, t, t), Mat::new(v, t, d.hd));
}

/// The backward pass of one block: from [q, k, v, o, do] (t x hd each) into [dq, dk, dv]
/// (overwritten), the probabilities recomputed.
fn block_backward(x: [&[f32]; 5], t: usize, window: Option<usize>, out: [&mut [f32]; 3]) {
    let mut p = vec![0f32; t * t];
    probabilities(&mut p, x[0], x[1], Dims { blocks: 1, t, hd: x[0].len() / t }, window);
    block_backward_with(x, &p, t, out);
}

/// [`block_backward`] with the block's probabilities `p` (t x t) from the forward pass.
/// dV = P^T dO; dP = dO V^T; dS = P * (dP - rowsum(dO * O)); dQ = dS K / sqrt(hd);
/// dK = dS^T Q / sqrt(hd).
pub(super) fn block_backward_with(x: [&[f32]; 5], p: &[f32], t: usize, out: [&mut [f32]; 3]) {
    let [qb, kb, vb, ob, gb] = x;
    let [dq, dk, dv] = out;
    let d = Dims { blocks: 1, t, hd: qb.len() / t };
    let scale = 1.0 / (d.hd as f32).sqrt();
    matmul(dv, false, Mat::new(p, t, t).t(), Mat::new(gb, t, d.hd));
    let mut ds = vec![0f32; t * t];
    matmul(&mut ds, false, Mat::new(gb, t, d.hd), Mat::new(vb, t, d.hd).t());
    for i in 0..t {
        let row = i * d.hd..(i + 1) * d.hd;
        let delta: f32 = gb[row.clone()].iter().zip(&ob[row]).map(|(a, b)| a * b).sum();
        let (ds_row, p_row) = (&mut ds[i * t..(i + 1) * t], &p[i * t..(i + 1) * t]);
        for (x, pi) in ds_row.iter_mut().zip(p_row) {
            *x = pi * (*x - delta) * scale;
        }
    }
    matmul(dq, false, Mat::new(&ds, t, t), Mat::new(kb, t, d.hd));
    matmul(dk, false, Mat::new(&ds, t, t).t(), Mat::new(qb, t, d.hd));
}

/// The probabilities P (t x t) of one block.
fn probabilities(p: &mut [f32], q: &[f32], k: &[f32], d: Dims, window: Option<usize>) {
    matmul(p, false, Mat::new(q, d.t, d.hd), Mat::new(k, d.t, d.hd).t());
    softmax_rows(p, d.t, window, 1.0 / (d.hd as f32).sqrt());
}

/// Runs `f(block index, output block)` over the blocks of `out` (each `size` long), on two
/// threads when there are two (at most two: the machines this trains on have two cores); every
/// block is independent, so the result does not depend on the split.
fn for_blocks(out: &mut [f32], size: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
    let blocks = out.len() / size.max(1);
    let run = |first: usize, part: &mut [f32]| {
        for (b, o) in part.chunks_mut(size).enumerate() {
            f(first + b, o);
        }
    };
    if crate::matmul::threads() > 1 && blocks > 1 {
        let (lo, hi) = out.split_at_mut(blocks / 2 * size);
        crate::matmul::join(|| run(0, lo), || run(blocks / 2, hi));
    } else {
        run(0, out);
    }
}

impl CustomOp3 for MaskedAttention {
    fn name(&self) -> &'static str {
        "masked-attention"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let d = Dims::of(l1.shape())?;
        if l2.shape() != l1.shape() || l3.shape() != l1.shape() {
            candle_core::bail!("{OP}: q, k and v shapes differ");
        }
        let (q, k, v) =
            (contiguous_f32(s1, l1, OP, "q")?, contiguous_f32(s2, l2, OP, "k")?, contiguous_f32(s3, l3, OP, "v")?);
        let mut out = vec![0f32; d.blocks * d.block()];
        let window = self.window;
        for_blocks(&mut out, d.block(), &|b, o| {
            let r = b * d.block()..(b + 1) * d.block();
            let mut p = vec![0f32; d.t * d.t];
            block_forward(&q[r.clone()], &k[r.clone()], &v[r], d.t, window, o, &mut p);
        });
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    /// Per block as in [`block_backward`].
    fn bwd(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        o: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = Dims::of(q.shape())?;
        let flat = |x: &Tensor| x.flatten_all().and_then(|x| x.to_vec1::<f32>());
        let (qv, kv, vv, ov, gv) = (flat(q)?, flat(k)?, flat(v)?, flat(o)?, flat(grad)?);
        let bs = d.block();
        // One output buffer of three blocks per (sequence, head): dq, dk, dv.
        let mut grads = vec![0f32; d.blocks * 3 * bs];
        let window = self.window;
        for_blocks(&mut grads, 3 * bs, &|b, g| {
            let r = b * bs..(b + 1) * bs;
            let (dq, rest) = g.split_at_mut(bs);
            let (dk, dv) = rest.split_at_mut(bs);
            let block = [&qv[r.clone()], &kv[r.clone()], &vv[r.clone()], &ov[r.clone()], &gv[r]];
            block_backward(block, d.t, window, [dq, dk, dv]);
        });
        let shape = q.shape().clone();
        let mut parts =
            [Vec::with_capacity(d.blocks * bs), Vec::with_capacity(d.blocks * bs), Vec::with_capacity(d.blocks * bs)];
        for g in grads.chunks(3 * bs) {
            for (part, src) in parts.iter_mut().zip(g.chunks(bs)) {
                part.extend_from_slice(src);
            }
        }
        let [dq, dk, dv] = parts;
        let dev = q.device();
        Ok((
            Some(Tensor::from_vec(dq, shape.clone(), dev)?),
            Some(Tensor::from_vec(dk, shape.clone(), dev)?),
            Some(Tensor::from_vec(dv, shape, dev)?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{D, Device, Tensor, Var};

    use super::{MaskedAttention, visible};
    use crate::nnutil::assert_close;

    /// The composite formulation the op replaces (candle's autograd differentiates it).
    fn composite(q: &Tensor, k: &Tensor, v: &Tensor, window: Option<usize>) -> Tensor {
        let (_, _, t, hd) = q.dims4().unwrap();
        let mask: Vec<f32> = (0..t * t).map(|x| if visible(x / t, x % t, window) { 0.0 } else { -1e9 }).collect();
        let mask = Tensor::from_vec(mask, (t, t), q.device()).unwrap();
        let att = (q.matmul(&k.t().unwrap()).unwrap() / (hd as f64).sqrt()).unwrap().broadcast_add(&mask).unwrap();
        candle_nn::ops::softmax(&att, D::Minus1).unwrap().matmul(v).unwrap()
    }

    /// Output and all three gradients match candle's composite attention under autograd, for
    /// the full prefix and for a window.
    #[test]
    fn matches_the_composite_attention_and_its_gradients() {
        let dev = Device::Cpu;
        for window in [None, Some(0), Some(3)] {
            let var = |seed: u64| {
                Var::from_tensor(
                    &Tensor::randn(0f32, 1.0, (2, 3, 9, 4), &dev).unwrap().affine(1.0, seed as f64 * 0.01).unwrap(),
                )
                .unwrap()
            };
            let (q, k, v) = (var(1), var(2), var(3));
            let w = Tensor::randn(0f32, 1.0, (2, 3, 9, 4), &dev).unwrap();
            let ours = q.as_tensor().apply_op3(k.as_tensor(), v.as_tensor(), MaskedAttention { window }).unwrap();
            let theirs = composite(q.as_tensor(), k.as_tensor(), v.as_tensor(), window);
            assert_close(&ours, &theirs, 1e-5, "output");
            let g_ours = (ours * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let g_theirs = (theirs * &w).unwrap().sum_all().unwrap().backward().unwrap();
            for (x, name) in [(&q, "dq"), (&k, "dk"), (&v, "dv")] {
                assert_close(g_ours.get(x.as_tensor()).unwrap(), g_theirs.get(x.as_tensor()).unwrap(), 1e-5, name);
            }
        }
    }
}
