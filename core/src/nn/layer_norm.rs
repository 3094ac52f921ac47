//! Layer norm over the last dimension: y = (x - mean) / sqrt(var + eps) * w + b, var the biased
//! variance (as `torch.layer_norm`); eps 1e-5 unless given (BERT's is 1e-12).
//!
//! The [`LayerNorm`] layer runs the row kernels here on buffers, and in candle the composite
//! formulation (the gradient test's reference).

use candle_core::{D, Tensor};

use super::{Back, Buf, Cache, CandleParams, Init, Layer, ParamId, Params, accumulate, add_grad};

const EPS: f32 = 1e-5;

/// A layer norm's weights (scale `w`, shift `b`, both of width `d`).
#[derive(Clone, Copy, Debug)]
pub struct LayerNorm {
    pub w: ParamId,
    pub b: ParamId,
    pub d: usize,
    /// Added to the variance.
    pub eps: f32,
}

impl LayerNorm {
    /// Declares `name.weight` (ones) and `name.bias` (zeros) of width `d`; eps 1e-5.
    pub fn new(p: &mut Params, name: &str, d: usize) -> Self {
        Self::with_eps(p, name, d, EPS)
    }

    /// [`Self::new`] with another eps (BERT's is 1e-12).
    pub fn with_eps(p: &mut Params, name: &str, d: usize, eps: f32) -> Self {
        let w = p.add(&format!("{name}.weight"), &[d], Init::Ones);
        let b = p.add(&format!("{name}.bias"), &[d], Init::Zeros);
        Self { w, b, d, eps }
    }
}

impl Layer for LayerNorm {
    fn forward(&self, p: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let mut y = vec![0f32; xs[0].data.len()];
        forward_rows_eps(&xs[0].data, p.get(self.w), p.get(self.b), self.eps, &mut y);
        (Buf::new(y, self.d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let x = &b.xs[0].data;
        let (mut dx, mut dw, mut db) = (vec![0f32; x.len()], vec![0f32; self.d], vec![0f32; self.d]);
        backward_rows(x, b.params.get(self.w), b.dy, self.eps, &mut dx, &mut dw, &mut db);
        accumulate(&mut b.grads[self.w.index()], dw);
        accumulate(&mut b.grads[self.b.index()], db);
        if b.need[0] {
            add_grad(&mut b.dx[0], dx);
        }
    }

    fn has_weights(&self) -> bool {
        true
    }

    /// The composite formulation (mean, variance, scale, shift), independent of the row kernels.
    fn candle(&self, p: &CandleParams, xs: &[&Tensor]) -> crate::Result<Tensor> {
        let x = xs[0];
        let mean = x.mean_keepdim(D::Minus1)?;
        let xc = x.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
        let xn = xc.broadcast_div(&(var + f64::from(self.eps))?.sqrt()?)?;
        Ok(xn.broadcast_mul(p.tensor(self.w))?.broadcast_add(p.tensor(self.b))?)
    }
}

/// The row's normalised values into `xn`; returns 1 / sqrt(var + eps).
#[inline]
fn normalise(x: &[f32], xn: &mut [f32], eps: f32) -> f32 {
    let d = x.len() as f32;
    let mean = x.iter().sum::<f32>() / d;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d;
    let inv = 1.0 / (var + eps).sqrt();
    for (o, v) in xn.iter_mut().zip(x) {
        *o = (v - mean) * inv;
    }
    inv
}

crate::wide::wide_fn! {
    /// y = the layer norm of each row of `x` (rows of `w.len()` values, `eps` added to the
    /// variance) times `w` plus `b`.
    fn forward_rows_eps(x: &[f32], w: &[f32], b: &[f32], eps: f32, y: &mut [f32]) {
        for (xr, yr) in x.chunks(w.len()).zip(y.chunks_mut(w.len())) {
            normalise(xr, yr, eps);
            for ((o, wi), bi) in yr.iter_mut().zip(w).zip(b) {
                *o = *o * wi + bi;
            }
        }
    }
}

/// The backward pass of [`forward_rows_eps`] for the output gradient `dy`: `dx` is overwritten,
/// the weight and bias gradients are added to `dw` and `db`.
fn backward_rows(x: &[f32], w: &[f32], dy: &[f32], eps: f32, dx: &mut [f32], dw: &mut [f32], db: &mut [f32]) {
    let d = w.len();
    let (mut xn, mut g) = (vec![0f32; d], vec![0f32; d]);
    for ((xr, gr), dxr) in x.chunks(d).zip(dy.chunks(d)).zip(dx.chunks_mut(d)) {
        let inv = normalise(xr, &mut xn, eps);
        for i in 0..d {
            dw[i] += gr[i] * xn[i];
            db[i] += gr[i];
            g[i] = gr[i] * w[i];
        }
        let mean_g = g.iter().sum::<f32>() / d as f32;
        let mean_gx = g.iter().zip(&xn).map(|(a, b)| a * b).sum::<f32>() / d as f32;
        for ((o, gi), xi) in dxr.iter_mut().zip(&g).zip(&xn) {
            *o = (gi - mean_g - xi * mean_gx) * inv;
        }
    }
}
