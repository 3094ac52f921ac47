//! GELU, tanh form (candle's `gelu`, PyTorch's `gelu(approximate="tanh")`).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad, kernels};
use crate::Result;

/// GELU of every value.
#[derive(Clone, Copy, Debug)]
pub struct Gelu;

impl Layer for Gelu {
    fn forward(&self, _: &Params, xs: &[&Buf], train: bool) -> (Buf, Cache) {
        let (th, y) = kernels::gelu(&xs[0].data);
        (Buf::new(y, xs[0].cols), if train { vec![th] } else { Vec::new() })
    }

    fn backward(&self, b: Back<'_>) {
        if b.need[0] {
            add_grad(&mut b.dx[0], kernels::gelu_back(b.dy, &b.xs[0].data, &b.cache[0]));
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(xs[0].gelu()?)
    }
}
