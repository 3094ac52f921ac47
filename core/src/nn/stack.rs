//! Token sequences side by side: inputs (N * t_i, d), each holding N sequences of t_i tokens,
//! become (N * sum t_i, d), every sequence's tokens input after input.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// Concatenation along the token axis of `n` sequences.
#[derive(Clone, Copy, Debug)]
pub struct Stack {
    pub n: usize,
}

impl Layer for Stack {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let d = xs.first().map_or(0, |x| x.cols);
        let mut y = Vec::with_capacity(xs.iter().map(|x| x.data.len()).sum());
        for s in 0..self.n {
            for x in xs {
                let per = x.data.len() / self.n.max(1);
                y.extend_from_slice(&x.data[s * per..(s + 1) * per]);
            }
        }
        (Buf::new(y, d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let total = b.dy.len() / self.n.max(1);
        let mut start = 0;
        for ((x, &need), slot) in b.xs.iter().zip(b.need).zip(b.dx.iter_mut()) {
            let per = x.data.len() / self.n.max(1);
            if need {
                let g = (0..self.n).flat_map(|s| &b.dy[s * total + start..s * total + start + per]).copied().collect();
                add_grad(slot, g);
            }
            start += per;
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let d = xs[0].dim(1)?;
        let seqs =
            xs.iter().map(|x| x.reshape((self.n, x.dim(0)? / self.n, d))).collect::<candle_core::Result<Vec<_>>>()?;
        let y = Tensor::cat(&seqs, 1)?;
        Ok(y.reshape((y.elem_count() / d, d))?)
    }
}
