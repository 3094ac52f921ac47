//! The rectifier, max(x, 0), elementwise.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// y = max(x, 0).
#[derive(Clone, Copy, Debug)]
pub struct Relu;

impl Layer for Relu {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        (Buf::new(xs[0].data.iter().map(|v| v.max(0.0)).collect(), xs[0].cols), Vec::new())
    }

    /// The gradient passes where the input is positive (0 at 0, as candle's).
    fn backward(&self, b: Back<'_>) {
        if b.need[0] {
            let g = b.dy.iter().zip(&b.xs[0].data).map(|(g, x)| if *x > 0.0 { *g } else { 0.0 }).collect();
            add_grad(&mut b.dx[0], g);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(xs[0].relu()?)
    }
}
