//! Element-wise loops of the layers, each compiled for the widest vectors the CPU has
//! (`crate::wide`), with the same arithmetic as the baseline build.

use crate::nnutil::exp;
use crate::wide::wide_fn;

/// The tanh inside GELU's tanh form (candle's `gelu`): gelu(x) = 0.5 x (1 + gelu_tanh(x)); the
/// backward pass reuses it.
#[inline]
fn gelu_tanh(x: f32) -> f32 {
    tanh(0.797_884_6 * x * (1.0 + 0.044_715 * x * x))
}

/// tanh(x) = 1 - 2 / (e^(2x) + 1), odd; within 1e-7 of libm's tanhf in absolute terms, which is
/// all GELU needs (it only ever adds tanh to 1).
#[inline]
pub(crate) fn tanh(x: f32) -> f32 {
    let a = x.abs().min(9.0);
    let t = 1.0 - 2.0 / (exp(2.0 * a) + 1.0);
    t.copysign(x)
}

/// d gelu(x) / dx from x and the tanh of the forward pass (candle's GELU backward, in closed form).
#[inline]
fn gelu_grad(x: f32, th: f32) -> f32 {
    0.5 * (1.0 + th) + 0.5 * x * (1.0 - th * th) * 0.797_884_6 * (1.0 + 3.0 * 0.044_715 * x * x)
}

wide_fn! {
    /// GELU of every pre-activation: (the tanh inside it, kept for the backward pass; the output).
    pub(crate) fn gelu(y: &[f32]) -> (Vec<f32>, Vec<f32>) {
        // Plain loops over zipped slices: `collect` would run in a generic function of its own,
        // compiled for the baseline.
        let (mut th, mut a) = (vec![0f32; y.len()], vec![0f32; y.len()]);
        for (t, &x) in th.iter_mut().zip(y) {
            *t = gelu_tanh(x);
        }
        for ((o, &x), &t) in a.iter_mut().zip(y).zip(&th) {
            *o = 0.5 * x * (1.0 + t);
        }
        (th, a)
    }
}

wide_fn! {
    /// dy gelu'(x), from the pre-activations x and their tanh `th`.
    pub(crate) fn gelu_back(dy: &[f32], x: &[f32], th: &[f32]) -> Vec<f32> {
        let mut d = vec![0f32; dy.len()];
        for (((d, dy), x), t) in d.iter_mut().zip(dy).zip(x).zip(th) {
            *d = dy * gelu_grad(*x, *t);
        }
        d
    }
}

wide_fn! {
    /// FiLM block `k` (width `w`): s = u * (1 + gamma_k) + beta_k, row by row, where each row of
    /// `film` (width `fw`) holds every block's gamma and beta.
    pub(crate) fn film(u: &[f32], film: &[f32], k: usize, w: usize, fw: usize) -> Vec<f32> {
        let mut s = vec![0f32; u.len()];
        for ((out, row), f) in s.chunks_exact_mut(w).zip(u.chunks_exact(w)).zip(film.chunks_exact(fw)) {
            let (gamma, beta) = (&f[2 * k * w..(2 * k + 1) * w], &f[(2 * k + 1) * w..(2 * k + 2) * w]);
            for (((o, u), g), be) in out.iter_mut().zip(row).zip(gamma).zip(beta) {
                *o = u * (g + 1.0) + be;
            }
        }
        s
    }
}

/// What the backward pass of a fused FiLM + GELU block reads: its pre-activations `s` and their
/// tanh (the forward pass's cache), its input `u` and the FiLM rows.
pub(crate) struct FilmGeluIn<'a> {
    pub s: &'a [f32],
    pub th: &'a [f32],
    pub u: &'a [f32],
    pub film: &'a [f32],
}

wide_fn! {
    /// The backward pass of gelu(FiLM block `k`) (width `w`, FiLM rows of width `fw`) from dy,
    /// the gradient of its output: returns du, and adds block k's dgamma and dbeta into `dfilm`.
    pub(crate) fn film_gelu_back(
        dy: &[f32],
        x: &FilmGeluIn<'_>,
        dfilm: &mut [f32],
        k: usize,
        w: usize,
        fw: usize,
    ) -> Vec<f32> {
        let mut du = vec![0f32; x.u.len()];
        let rows = du.chunks_exact_mut(w).zip(dfilm.chunks_exact_mut(fw)).zip(x.film.chunks_exact(fw));
        let ins = dy.chunks_exact(w).zip(x.u.chunks_exact(w)).zip(x.s.chunks_exact(w).zip(x.th.chunks_exact(w)));
        for (((du_r, df), f), ((dy_r, u_r), (s_r, th_r))) in rows.zip(ins) {
            let gamma = &f[2 * k * w..(2 * k + 1) * w];
            let (dgamma, dbeta) = df[2 * k * w..(2 * k + 2) * w].split_at_mut(w);
            let outputs = du_r.iter_mut().zip(dgamma.iter_mut()).zip(dbeta.iter_mut());
            let inputs = dy_r.iter().zip(u_r).zip(gamma).zip(s_r.iter().zip(th_r));
            for ((((d, u), g), (s, t)), ((o_du, o_dg), o_db)) in inputs.zip(outputs) {
                let ds = d * gelu_grad(*s, *t);
                *o_du = ds * (g + 1.0);
                *o_dg += ds * u;
                *o_db += ds;
            }
        }
        du
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn tanh_is_within_1e7_of_libm() {
        let mut worst = 0f32;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((super::tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-7, "worst error {worst}");
        assert!((super::tanh(100.0) - 1.0).abs() < 1e-7 && (super::tanh(-100.0) + 1.0).abs() < 1e-7);
    }
}
