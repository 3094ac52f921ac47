//! A dense layer: y = x W^T + b, W stored (n_out, n_in) row-major as candle and PyTorch store it.

use candle_core::{Module, Tensor};

use super::{Back, Buf, CandleParams, Init, Layer, ParamId, Params, accumulate, add_grad};
use crate::Result;

/// Rows up to which the forward pass runs weight row by weight row (a single sample, one short
/// text), not gemm: below this, packing the weights for gemm costs more than the product.
const FEW_ROWS: usize = 8;

/// A dense layer's weights.
#[derive(Clone, Copy, Debug)]
pub struct Linear {
    pub w: ParamId,
    pub b: ParamId,
    pub n_in: usize,
    pub n_out: usize,
}

impl Linear {
    /// Declares `name.weight` (n_out, n_in), U(+/-1/sqrt(n_in)), and `name.bias` (n_out), zeros.
    pub fn new(p: &mut Params, name: &str, n_in: usize, n_out: usize) -> Self {
        let w = p.add(&format!("{name}.weight"), &[n_out, n_in], Init::Uniform { fan_in: n_in });
        let b = p.add(&format!("{name}.bias"), &[n_out], Init::Zeros);
        Self { w, b, n_in, n_out }
    }
}

impl Layer for Linear {
    fn forward(&self, p: &Params, xs: &[&Buf], _train: bool) -> (Buf, super::Cache) {
        let x = xs[0];
        debug_assert_eq!(x.cols, self.n_in, "linear: input width");
        let (w, b) = (p.get(self.w), p.get(self.b));
        let y = if x.rows() <= FEW_ROWS {
            crate::matmul::few_rows(w, b, &x.data, x.rows())
        } else {
            crate::matmul::linear(w, b, &x.data, x.rows())
        };
        (Buf::new(y, self.n_out), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let x = b.xs[0];
        let (dw, db, dx) =
            crate::matmul::linear_back(b.params.get(self.w), self.n_out, b.dy, &x.data, x.rows(), b.need[0]);
        accumulate(&mut b.grads[self.w.0], dw);
        accumulate(&mut b.grads[self.b.0], db);
        if let Some(dx) = dx {
            add_grad(&mut b.dx[0], dx);
        }
    }

    fn has_weights(&self) -> bool {
        true
    }

    fn candle(&self, p: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let l = candle_nn::Linear::new(p.tensor(self.w).clone(), Some(p.tensor(self.b).clone()));
        Ok(l.forward(xs[0])?)
    }
}
