//! The dot product of two inputs row by row: (rows, d) and (rows, d) give (rows, 1) (a read-out
//! whose weights differ per row).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;
use crate::nnutil::dot;

/// y_r = a_r . b_r.
#[derive(Clone, Copy, Debug)]
pub struct Dot;

impl Layer for Dot {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let d = xs[0].cols.max(1);
        let y = xs[0].data.chunks_exact(d).zip(xs[1].data.chunks_exact(d)).map(|(a, b)| dot(a, b)).collect();
        (Buf::new(y, 1), Vec::new())
    }

    /// d a_r = dy_r b_r, d b_r = dy_r a_r.
    fn backward(&self, b: Back<'_>) {
        let d = b.xs[0].cols.max(1);
        for (i, j) in [(0, 1), (1, 0)] {
            if b.need[i] {
                let g =
                    b.xs[j].data.chunks_exact(d).zip(b.dy).flat_map(|(o, &g)| o.iter().map(move |x| g * x)).collect();
                add_grad(&mut b.dx[i], g);
            }
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok((xs[0] * xs[1])?.sum_keepdim(1)?)
    }
}
