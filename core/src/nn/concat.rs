//! Inputs side by side: the columns of each row, input after input.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// Concatenation along the columns.
#[derive(Clone, Copy, Debug)]
pub struct Concat;

impl Layer for Concat {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let rows = xs.first().map_or(0, |x| x.rows());
        let cols: usize = xs.iter().map(|x| x.cols).sum();
        let mut y = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for x in xs {
                y.extend_from_slice(&x.data[r * x.cols..(r + 1) * x.cols]);
            }
        }
        (Buf::new(y, cols), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let cols = b.y.cols;
        let mut start = 0;
        for ((x, &need), slot) in b.xs.iter().zip(b.need).zip(b.dx.iter_mut()) {
            if need {
                add_grad(slot, b.dy.chunks_exact(cols).flat_map(|row| &row[start..start + x.cols]).copied().collect());
            }
            start += x.cols;
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(Tensor::cat(xs, 1)?)
    }
}
