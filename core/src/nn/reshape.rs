//! The same values, row-major, read with another number of columns: (rows, cols) as
//! (rows * cols / c, c), e.g. an action chunk (N, horizon * a) as tokens (N * horizon, a).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// Rows of `cols` columns.
#[derive(Clone, Copy, Debug)]
pub struct Reshape {
    pub cols: usize,
}

impl Layer for Reshape {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        (Buf::new(xs[0].data.clone(), self.cols), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        if b.need[0] {
            add_grad(&mut b.dx[0], b.dy.to_vec());
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(xs[0].reshape((xs[0].elem_count() / self.cols, self.cols))?)
    }
}
