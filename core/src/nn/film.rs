//! FiLM (feature-wise linear modulation) of block `k`: s = u * (1 + gamma_k) + beta_k, where
//! each row of the second input holds every block's gamma and beta (widths w: gamma_0, beta_0,
//! gamma_1, ...), w the width of u.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad, grad_zeros, kernels};
use crate::Result;

/// FiLM with block `k`'s scale and shift; inputs (u, film).
#[derive(Clone, Copy, Debug)]
pub struct Film {
    pub k: usize,
}

impl Layer for Film {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let (u, f) = (xs[0], xs[1]);
        (Buf::new(kernels::film(&u.data, &f.data, self.k, u.cols, f.cols), u.cols), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let (u, f) = (b.xs[0], b.xs[1]);
        // Block k's columns of the FiLM input's gradient are added in place: the blocks share
        // one buffer instead of each making one of the whole width.
        let mut scratch = Vec::new();
        let dfilm = if b.need[1] {
            grad_zeros(&mut b.dx[1], f.data.len())
        } else {
            scratch.resize(f.data.len(), 0.0);
            &mut scratch
        };
        let du = kernels::film_back(b.dy, &u.data, &f.data, dfilm, self.k, u.cols, f.cols);
        if b.need[0] {
            add_grad(&mut b.dx[0], du);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let (u, f) = (xs[0], xs[1]);
        let w = u.dim(1)?;
        let gamma = f.narrow(1, 2 * self.k * w, w)?;
        let beta = f.narrow(1, (2 * self.k + 1) * w, w)?;
        Ok(u.broadcast_mul(&(gamma + 1.0)?)?.broadcast_add(&beta)?)
    }
}
