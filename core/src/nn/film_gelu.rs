//! FiLM (feature-wise linear modulation) of block `k` followed by GELU, as one layer:
//! y = gelu(u * (1 + gamma_k) + beta_k), where each row of the second input holds every block's
//! gamma and beta (widths w: gamma_0, beta_0, gamma_1, ...), w the width of u. The MLP policy's
//! hidden layers are this; fused, the backward pass is one loop over the block.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad, grad_zeros, kernels};
use crate::Result;

/// gelu(FiLM) with block `k`'s scale and shift; inputs (u, film).
#[derive(Clone, Copy, Debug)]
pub struct FilmGelu {
    pub k: usize,
}

impl Layer for FilmGelu {
    fn forward(&self, _: &Params, xs: &[&Buf], train: bool) -> (Buf, Cache) {
        let (u, f) = (xs[0], xs[1]);
        let s = kernels::film(&u.data, &f.data, self.k, u.cols, f.cols);
        let (th, y) = kernels::gelu(&s);
        (Buf::new(y, u.cols), if train { vec![s, th] } else { Vec::new() })
    }

    fn backward(&self, b: Back<'_>) {
        let (u, f) = (b.xs[0], b.xs[1]);
        let mut scratch = Vec::new();
        let dfilm = if b.need[1] {
            grad_zeros(&mut b.dx[1], f.data.len())
        } else {
            scratch.resize(f.data.len(), 0.0);
            &mut scratch
        };
        let x = kernels::FilmGeluIn { s: &b.cache[0], th: &b.cache[1], u: &u.data, film: &f.data };
        let du = kernels::film_gelu_back(b.dy, &x, dfilm, self.k, u.cols, f.cols);
        if b.need[0] {
            add_grad(&mut b.dx[0], du);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let (u, f) = (xs[0], xs[1]);
        let w = u.dim(1)?;
        let gamma = f.narrow(1, 2 * self.k * w, w)?;
        let beta = f.narrow(1, (2 * self.k + 1) * w, w)?;
        Ok(u.broadcast_mul(&(gamma + 1.0)?)?.broadcast_add(&beta)?.gelu()?)
    }
}
