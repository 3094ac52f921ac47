//! The policy training step's element-wise loops (GELU, FiLM and their backward passes), each
//! compiled for the widest vectors the CPU has (`crate::wide`), with the same arithmetic as the
//! baseline build.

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
pub(super) fn tanh(x: f32) -> f32 {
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
    pub(super) fn gelu(y: &[f32]) -> (Vec<f32>, Vec<f32>) {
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
    /// d *= gelu'(x), from the pre-activations x and their tanh `th`.
    pub(super) fn gelu_back(d: &mut [f32], x: &[f32], th: &[f32]) {
        for ((d, x), t) in d.iter_mut().zip(x).zip(th) {
            *d *= gelu_grad(*x, *t);
        }
    }
}

wide_fn! {
    /// FiLM block `k` (width `w`): s = u * (1 + gamma_k) + beta_k, row by row, where each row of
    /// `film` (width `fw`) holds every block's gamma and beta.
    pub(super) fn film(u: &[f32], film: &[f32], k: usize, w: usize, fw: usize) -> Vec<f32> {
        let mut s = Vec::with_capacity(u.len());
        for (row, f) in u.chunks_exact(w).zip(film.chunks_exact(fw)) {
            let (gamma, beta) = (&f[2 * k * w..(2 * k + 1) * w], &f[(2 * k + 1) * w..(2 * k + 2) * w]);
            s.extend(row.iter().zip(gamma).zip(beta).map(|((u, g), be)| u * (g + 1.0) + be));
        }
        s
    }
}

/// What the backward pass of FiLM block `k` reads: its pre-activations `s`, their tanh, the
/// gradient `dh` of its output, its linear output `u` and the FiLM rows.
pub(super) struct FilmBack<'a> {
    pub s: &'a [f32],
    pub th: &'a [f32],
    pub dh: &'a [f32],
    pub u: &'a [f32],
    pub film: &'a [f32],
}

wide_fn! {
    /// The backward pass of FiLM block `k` (width `w`, FiLM rows of width `fw`) through its GELU:
    /// returns du and writes block k's dgamma and dbeta into `dfilm`.
    pub(super) fn film_back(x: &FilmBack<'_>, dfilm: &mut [f32], k: usize, w: usize, fw: usize) -> Vec<f32> {
        let mut du = vec![0f32; x.u.len()];
        // Row by row over zipped slices (no index arithmetic), so the loop vectorises.
        for (r, (du_r, df)) in du.chunks_exact_mut(w).zip(dfilm.chunks_exact_mut(fw)).enumerate() {
            let gamma = &x.film[r * fw + 2 * k * w..r * fw + (2 * k + 1) * w];
            let (dgamma, dbeta) = df[2 * k * w..(2 * k + 2) * w].split_at_mut(w);
            let row = r * w..(r + 1) * w;
            let inputs = x.s[row.clone()]
                .iter()
                .zip(&x.th[row.clone()])
                .zip(&x.dh[row.clone()])
                .zip(&x.u[row])
                .zip(gamma);
            let outputs = du_r.iter_mut().zip(dgamma.iter_mut()).zip(dbeta.iter_mut());
            for (((((x, t), d), u), g), ((o_du, o_dg), o_db)) in inputs.zip(outputs) {
                let ds = d * gelu_grad(*x, *t);
                *o_du = ds * (g + 1.0);
                *o_dg = ds * u;
                *o_db = ds;
            }
        }
        du
    }
}
