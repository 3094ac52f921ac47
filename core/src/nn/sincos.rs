//! The sinusoidal embedding of a scalar per row: [sin(t f_1), .., sin(t f_n), cos(t f_1), ..,
//! cos(t f_n)], frequencies from 1 to 1000 (t in [0, 1]), the flow time's embedding.

use candle_core::{D, Tensor};

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;

/// Embedding of width `2 * freqs.len()` of a one-column input.
#[derive(Clone, Debug)]
pub struct SinCos {
    pub freqs: Vec<f32>,
}

impl SinCos {
    /// `dim / 2` frequencies spaced evenly in log from 1 to 1000.
    pub fn new(dim: usize) -> Self {
        let half = dim / 2;
        let freqs = (0..half).map(|k| (1000f32.ln() * k as f32 / (half.max(2) - 1) as f32).exp()).collect();
        Self { freqs }
    }
}

impl Layer for SinCos {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let mut y = Vec::with_capacity(xs[0].data.len() * 2 * self.freqs.len());
        for &t in &xs[0].data {
            y.extend(self.freqs.iter().map(|f| (t * f).sin()));
            y.extend(self.freqs.iter().map(|f| (t * f).cos()));
        }
        (Buf::new(y, 2 * self.freqs.len()), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        // d/dt of sin(t f) is f cos(t f) and of cos(t f) is -f sin(t f); the output holds both.
        let n = self.freqs.len();
        if b.need[0] {
            let dt =
                b.dy.chunks_exact(2 * n)
                    .zip(b.y.data.chunks_exact(2 * n))
                    .map(|(d, y)| (0..n).map(|k| self.freqs[k] * (d[k] * y[n + k] - d[n + k] * y[k])).sum::<f32>())
                    .collect();
            add_grad(&mut b.dx[0], dt);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        let f = Tensor::from_slice(&self.freqs, (1, self.freqs.len()), xs[0].device())?;
        let arg = xs[0].broadcast_mul(&f)?;
        Ok(Tensor::cat(&[arg.sin()?, arg.cos()?], D::Minus1)?)
    }
}
