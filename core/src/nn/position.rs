//! A learned embedding per token position, added to every sequence: y[s, i] = x[s, i] + P[i].

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Init, Layer, ParamId, Params, accumulate, add_grad};
use crate::Result;

/// Position embeddings P (t, d).
#[derive(Clone, Copy, Debug)]
pub struct Position {
    pub p: ParamId,
    pub t: usize,
    pub d: usize,
}

impl Position {
    /// Declares `name` (t, d), drawn U(+/-1/sqrt(d)).
    pub fn new(params: &mut Params, name: &str, t: usize, d: usize) -> Self {
        Self { p: params.add(name, &[t, d], Init::Uniform { fan_in: d }), t, d }
    }
}

impl Layer for Position {
    fn forward(&self, p: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let table = p.get(self.p);
        let mut y = xs[0].data.clone();
        for seq in y.chunks_exact_mut(self.t * self.d) {
            seq.iter_mut().zip(table).for_each(|(a, b)| *a += b);
        }
        (Buf::new(y, self.d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let mut dp = vec![0f32; self.t * self.d];
        for seq in b.dy.chunks_exact(self.t * self.d) {
            dp.iter_mut().zip(seq).for_each(|(a, g)| *a += g);
        }
        accumulate(&mut b.grads[self.p.index()], dp);
        if b.need[0] {
            add_grad(&mut b.dx[0], b.dy.to_vec());
        }
    }

    fn has_weights(&self) -> bool {
        true
    }

    fn candle(&self, p: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let n = xs[0].dim(0)? / self.t;
        let x = xs[0].reshape((n, self.t, self.d))?;
        let y = x.broadcast_add(&p.tensor(self.p).unsqueeze(0)?)?;
        Ok(y.reshape((n * self.t, self.d))?)
    }
}
