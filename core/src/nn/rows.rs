//! Rows picked from one or more inputs of one width, in any order and any number of times: a
//! selection (the rows a head reads), a broadcast (a sequence's condition on each of its steps),
//! or an interleaving (a condition token before each packed sequence).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, grad_zeros};
use crate::Result;

/// Output row r is row `from[r].1` of input `from[r].0`.
#[derive(Clone, Debug)]
pub struct Rows {
    pub from: Vec<(usize, usize)>,
}

impl Rows {
    /// Rows `index` of a single input.
    pub fn of(index: impl IntoIterator<Item = usize>) -> Self {
        Self { from: index.into_iter().map(|r| (0, r)).collect() }
    }
}

impl Layer for Rows {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let d = xs.first().map_or(0, |x| x.cols);
        let mut y = Vec::with_capacity(self.from.len() * d);
        for &(i, r) in &self.from {
            y.extend_from_slice(&xs[i].data[r * d..(r + 1) * d]);
        }
        (Buf::new(y, d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let d = b.y.cols;
        for (&(i, r), g) in self.from.iter().zip(b.dy.chunks_exact(d.max(1))) {
            if b.need[i] {
                let dx = grad_zeros(&mut b.dx[i], b.xs[i].data.len());
                dx[r * d..(r + 1) * d].iter_mut().zip(g).for_each(|(a, g)| *a += g);
            }
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let mut first = Vec::with_capacity(xs.len());
        let mut at = 0u32;
        for x in xs {
            first.push(at);
            at += x.dim(0)? as u32;
        }
        let index: Vec<u32> = self.from.iter().map(|&(i, r)| first[i] + r as u32).collect();
        let index = Tensor::from_vec(index, self.from.len(), xs[0].device())?;
        Ok(Tensor::cat(xs, 0)?.contiguous()?.index_select(&index, 0)?)
    }
}
