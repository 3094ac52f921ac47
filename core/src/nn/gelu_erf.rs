//! GELU in its erf form, x / 2 * (1 + erf(x / sqrt 2)) (BERT's; candle's `gelu_erf`, PyTorch's
//! default `gelu`).

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Layer, Params, add_grad};
use crate::Result;
use crate::nnutil::exp;

/// GELU (erf form) of every value.
#[derive(Clone, Copy, Debug)]
pub struct GeluErf;

crate::wide::wide_fn! {
    fn forward_all(x: &[f32], y: &mut [f32]) {
        for (o, &v) in y.iter_mut().zip(x) {
            *o = 0.5 * v * (1.0 + erf(v * std::f32::consts::FRAC_1_SQRT_2));
        }
    }
}

impl Layer for GeluErf {
    fn forward(&self, _: &Params, xs: &[&Buf], _train: bool) -> (Buf, Cache) {
        let mut y = vec![0f32; xs[0].data.len()];
        forward_all(&xs[0].data, &mut y);
        (Buf::new(y, xs[0].cols), Vec::new())
    }

    /// d/dx = (1 + erf(x / sqrt 2)) / 2 + x phi(x), phi the standard normal density.
    fn backward(&self, b: Back<'_>) {
        if b.need[0] {
            let inv_sqrt_2pi = 1.0 / (2.0 * std::f32::consts::PI).sqrt();
            let d =
                b.dy.iter()
                    .zip(&b.xs[0].data)
                    .map(|(g, &x)| {
                        let cdf = 0.5 * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2));
                        g * (cdf + x * inv_sqrt_2pi * exp(-0.5 * x * x))
                    })
                    .collect();
            add_grad(&mut b.dx[0], d);
        }
    }

    fn candle(&self, _: &CandleParams, xs: &[&Tensor]) -> Result<Tensor> {
        Ok(xs[0].gelu_erf()?)
    }
}

/// erf(x) within 6e-7: Abramowitz and Stegun's 7.1.26 (1.5e-7) plus rounding in f32, in plain
/// arithmetic that vectorises. GELU multiplies the error by x / 2.
#[inline]
fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t * (0.254_829_6 + t * (-0.284_496_72 + t * (1.421_413_8 + t * (-1.453_152 + t * 1.061_405_4))));
    (1.0 - poly * exp(-a * a)).copysign(x)
}

#[cfg(test)]
mod tests {
    #[test]
    fn erf_is_within_6e7_of_its_series() {
        let worst = (-30_000..=30_000)
            .map(|i| i as f32 * 1e-4)
            .map(|x| (super::erf(x) - series_erf(x)).abs())
            .fold(0f32, f32::max);
        assert!(worst < 6e-7, "worst error {worst}");
        // erf(4) = 0.99999998458..., erf(-6) = -1 to within 3e-17.
        assert!((super::erf(4.0) - 0.999_999_98).abs() < 6e-7 && (super::erf(-6.0) + 1.0).abs() < 6e-7);
    }

    /// erf by its Maclaurin series in f64 (the terms stay below e^9, so about 12 digits survive).
    fn series_erf(x: f32) -> f32 {
        let x = f64::from(x);
        let (mut term, mut sum, mut n) = (x, x, 0.0);
        while term.abs() > 1e-18 {
            n += 1.0;
            term *= -x * x / n;
            sum += term / (2.0 * n + 1.0);
        }
        (sum * 2.0 / std::f64::consts::PI.sqrt()) as f32
    }
}
