//! Multiplication by a fixed mask of the input's shape: inverted dropout (0, or 1 / (1 - p)).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// y = x * mask, element by element (mask row-major, x's shape).
#[derive(Clone, Debug)]
pub struct Mask {
    pub mask: Vec<f32>,
}

impl Layer for Mask {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let y = xs[0].data.iter().zip(&self.mask).map(|(x, m)| x * m).collect();
        (Buf::new(y, xs[0].cols), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        if b.need[0] {
            add_grad(&mut b.dx[0], b.dy.iter().zip(&self.mask).map(|(d, m)| d * m).collect());
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let m = Tensor::from_slice(&self.mask, xs[0].dims(), xs[0].device())?;
        Ok((xs[0] * m)?)
    }
}
