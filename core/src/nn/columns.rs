//! Columns `start..start + len` of every row.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, grad_zeros};
use crate::Result;

/// A block of columns.
#[derive(Clone, Copy, Debug)]
pub struct Columns {
    pub start: usize,
    pub len: usize,
}

impl Layer for Columns {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let x = xs[0];
        let y =
            x.data.chunks_exact(x.cols.max(1)).flat_map(|r| &r[self.start..self.start + self.len]).copied().collect();
        (Buf::new(y, self.len), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        if !b.need[0] {
            return;
        }
        let x = b.xs[0];
        let dx = grad_zeros(&mut b.dx[0], x.data.len());
        for (row, d) in dx.chunks_exact_mut(x.cols.max(1)).zip(b.dy.chunks_exact(self.len.max(1))) {
            row[self.start..self.start + self.len].iter_mut().zip(d).for_each(|(a, g)| *a += g);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(xs[0].narrow(1, self.start, self.len)?)
    }
}
