//! Layer norm over the last dimension: y = (x - mean) / sqrt(var + eps) * w + b, var the biased
//! variance (as `torch.layer_norm`); eps 1e-5 unless given (BERT's is 1e-12).
//!
//! Three forms share the row kernels here: the [`LayerNorm`] layer (buffers, and in candle the
//! composite formulation, the gradient test's reference), and [`LayerNormOp`], one candle op
//! with this backward pass for networks still run through candle's autograd (candle-nn 0.11's
//! fused layer norm has no backward pass, and the composite version made about nine tensors
//! forward and twenty backward per call).

use candle_core::{CpuStorage, CustomOp3, D, Layout, Shape, Tensor};

use super::{Back, Buf, Cache, CandleParams, Init, Layer, ParamId, Params, accumulate, add_grad};
use crate::nnutil::contiguous_f32;

/// The op's name in errors.
const OP: &str = "layer norm";

const EPS: f32 = 1e-5;

/// A layer norm's weights (scale `w`, shift `b`, both of width `d`).
#[derive(Clone, Copy, Debug)]
pub struct LayerNorm {
    pub w: ParamId,
    pub b: ParamId,
    pub d: usize,
}

impl LayerNorm {
    /// Declares `name.weight` (ones) and `name.bias` (zeros) of width `d`.
    pub fn new(p: &mut Params, name: &str, d: usize) -> Self {
        let w = p.add(&format!("{name}.weight"), &[d], Init::Ones);
        let b = p.add(&format!("{name}.bias"), &[d], Init::Zeros);
        Self { w, b, d }
    }
}

impl Layer for LayerNorm {
    fn forward(&self, p: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let mut y = vec![0f32; xs[0].data.len()];
        forward_rows(&xs[0].data, p.get(self.w), p.get(self.b), &mut y);
        (Buf::new(y, self.d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let x = &b.xs[0].data;
        let (mut dx, mut dw, mut db) = (vec![0f32; x.len()], vec![0f32; self.d], vec![0f32; self.d]);
        backward_rows(x, b.params.get(self.w), b.dy, &mut dx, &mut dw, &mut db);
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
        let xn = xc.broadcast_div(&(var + f64::from(EPS))?.sqrt()?)?;
        Ok(xn.broadcast_mul(p.tensor(self.w))?.broadcast_add(p.tensor(self.b))?)
    }
}

/// The layer-norm op for candle's autograd: arguments x (.., d), weight (d), bias (d).
pub struct LayerNormOp;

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

/// y = the layer norm of each row of `x` (rows of `w.len()` values) times `w` plus `b`.
pub(crate) fn forward_rows(x: &[f32], w: &[f32], b: &[f32], y: &mut [f32]) {
    forward_rows_eps(x, w, b, EPS, y);
}

crate::wide::wide_fn! {
    /// [`forward_rows`] with `eps` in the variance (BERT's is 1e-12).
    pub(crate) fn forward_rows_eps(x: &[f32], w: &[f32], b: &[f32], eps: f32, y: &mut [f32]) {
        for (xr, yr) in x.chunks(w.len()).zip(y.chunks_mut(w.len())) {
            normalise(xr, yr, eps);
            for ((o, wi), bi) in yr.iter_mut().zip(w).zip(b) {
                *o = *o * wi + bi;
            }
        }
    }
}

/// The backward pass of [`forward_rows`] for the output gradient `dy`: `dx` is overwritten, the
/// weight and bias gradients are added to `dw` and `db`.
pub(crate) fn backward_rows(x: &[f32], w: &[f32], dy: &[f32], dx: &mut [f32], dw: &mut [f32], db: &mut [f32]) {
    let d = w.len();
    let (mut xn, mut g) = (vec![0f32; d], vec![0f32; d]);
    for ((xr, gr), dxr) in x.chunks(d).zip(dy.chunks(d)).zip(dx.chunks_mut(d)) {
        let inv = normalise(xr, &mut xn, EPS);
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

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        "layer-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, w, b) = (
            contiguous_f32(s1, l1, OP, "x")?,
            contiguous_f32(s2, l2, OP, "weight")?,
            contiguous_f32(s3, l3, OP, "bias")?,
        );
        let d = l1.shape().dims().last().copied().unwrap_or(0);
        if d == 0 || w.len() != d || b.len() != d {
            candle_core::bail!("{OP}: width {d}, weight {} and bias {} differ", w.len(), b.len());
        }
        let mut y = vec![0f32; x.len()];
        forward_rows(x, w, b, &mut y);
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    /// dw = sum over rows of dy * xn, db = sum of dy; with g = dy * w,
    /// dx = (g - mean(g) - xn * mean(g * xn)) / sqrt(var + eps).
    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _y: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let flat = |t: &Tensor| t.flatten_all().and_then(|t| t.to_vec1::<f32>());
        let (xv, wv, gv) = (flat(x)?, flat(w)?, flat(grad)?);
        let d = wv.len();
        let (mut dx, mut dw, mut db) = (vec![0f32; xv.len()], vec![0f32; d], vec![0f32; d]);
        backward_rows(&xv, &wv, &gv, &mut dx, &mut dw, &mut db);
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, x.shape().clone(), dev)?),
            Some(Tensor::from_vec(dw, w.shape().clone(), dev)?),
            Some(Tensor::from_vec(db, w.shape().clone(), dev)?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{D, Device, Tensor, Var};

    use super::LayerNormOp;
    use crate::nnutil::assert_close;

    /// The composite formulation the op replaces.
    fn composite(x: &Tensor, w: &Tensor, b: &Tensor) -> Tensor {
        let mean = x.mean_keepdim(D::Minus1).unwrap();
        let xc = x.broadcast_sub(&mean).unwrap();
        let var = xc.sqr().unwrap().mean_keepdim(D::Minus1).unwrap();
        let xn = xc.broadcast_div(&(var + 1e-5).unwrap().sqrt().unwrap()).unwrap();
        xn.broadcast_mul(w).unwrap().broadcast_add(b).unwrap()
    }

    /// Output and the gradients of x, weight and bias match candle's composite layer norm.
    #[test]
    fn matches_the_composite_layer_norm_and_its_gradients() {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&(Tensor::randn(0f32, 2.0, (3, 5, 8), &dev).unwrap() + 0.7).unwrap()).unwrap();
        let w = Var::from_tensor(&Tensor::randn(1f32, 0.3, 8, &dev).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.3, 8, &dev).unwrap()).unwrap();
        let probe = Tensor::randn(0f32, 1.0, (3, 5, 8), &dev).unwrap();
        let ours = x.as_tensor().apply_op3(w.as_tensor(), b.as_tensor(), LayerNormOp).unwrap();
        let theirs = composite(x.as_tensor(), w.as_tensor(), b.as_tensor());
        assert_close(&ours, &theirs, 1e-5, "output");
        let g_ours = (ours * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        let g_theirs = (theirs * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        for (v, name) in [(&x, "dx"), (&w, "dw"), (&b, "db")] {
            assert_close(g_ours.get(v.as_tensor()).unwrap(), g_theirs.get(v.as_tensor()).unwrap(), 1e-5, name);
        }
    }
}
