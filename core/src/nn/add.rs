//! The sum of two inputs of one shape (a residual connection).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// y = a + b.
#[derive(Clone, Copy, Debug)]
pub struct Add;

impl Layer for Add {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let y = xs[0].data.iter().zip(&xs[1].data).map(|(a, b)| a + b).collect();
        (Buf::new(y, xs[0].cols), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        for (slot, &need) in b.dx.iter_mut().zip(b.need) {
            if need {
                add_grad(slot, b.dy.to_vec());
            }
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok((xs[0] + xs[1])?)
    }
}
