//! Helpers shared by the candle networks: seeded initialisation and weight snapshots.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;

use crate::{Error, Result};

/// Re-draws every weight of `varmap` from our seeded generator (candle's CPU generator cannot be
/// seeded): matrices U(+/-1/sqrt(fan_in)), vectors zero; layer norms (names containing "ln") are
/// left at (1, 0).
pub fn seeded_init(varmap: &VarMap, seed: u64, stream: u64, device: &Device) -> Result<()> {
    let mut rng = crate::rng::Rng::derive(seed, stream);
    let data = varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        if name.contains("ln") {
            continue;
        }
        let n: usize = dims.iter().product();
        let vals: Vec<f32> = if dims.len() == 2 && !name.ends_with("bias") {
            let bound = 1.0 / (dims[1] as f64).sqrt();
            (0..n).map(|_| rng.uniform(-bound, bound) as f32).collect()
        } else {
            vec![0.0; n]
        };
        var.set(&Tensor::from_vec(vals, dims, device)?)?;
    }
    Ok(())
}

/// A copy of every weight.
pub fn snapshot(varmap: &VarMap) -> Result<BTreeMap<String, Tensor>> {
    let data = varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
    data.iter().map(|(k, v)| Ok((k.clone(), v.as_tensor().detach().copy()?))).collect()
}

/// Sets the weights named in `snap`.
pub fn restore(varmap: &VarMap, snap: &BTreeMap<String, Tensor>) -> Result<()> {
    let data = varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
    for (k, v) in data.iter() {
        if let Some(t) = snap.get(k) {
            v.set(t)?;
        }
    }
    Ok(())
}

/// Saves `varmap` as safetensors at `path`, through a temporary file renamed into place.
pub fn save_varmap(varmap: &VarMap, path: &std::path::Path) -> Result<()> {
    let tmp = path.with_extension("safetensors.tmp");
    varmap.save(&tmp).map_err(|e| Error::Invalid(format!("{}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// e^x for |x| <= 88 (Cephes' expf: 2^n times a degree-6 polynomial, within 2 ulp), in plain
/// arithmetic the compiler can vectorise, unlike libm's.
#[inline]
pub(crate) fn exp(x: f32) -> f32 {
    const SHIFT: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by adding and subtracting 1.5 * 2^23 (exact for |v| < 2^22); the sum's
    // low mantissa bits then hold n, from which 2^n is built with integer arithmetic. Both
    // vectorise, where `round()` (a libm call on x86-64 without SSE4.1) and the saturating
    // `as i32` would not.
    let shifted = x * std::f32::consts::LOG2_E + SHIFT;
    let n = shifted - SHIFT;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_66;
    let p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    // shifted's bits are 0x4B40_0000 + n, n in -126..=127 after the clamp: the exponent n + 127.
    e * f32::from_bits(shifted.to_bits().wrapping_sub(0x4B40_0000 - 127) << 23)
}

/// The f32 values of a contiguous CPU storage, for a custom op's forward pass; the error names
/// the op and the argument.
pub(crate) fn contiguous_f32<'a>(
    s: &'a candle_core::CpuStorage,
    l: &candle_core::Layout,
    op: &str,
    what: &str,
) -> candle_core::Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(v) = s else { candle_core::bail!("{op}: {what} is not f32") };
    let Some((start, end)) = l.contiguous_offsets() else { candle_core::bail!("{op}: {what} is not contiguous") };
    Ok(&v[start..end])
}

/// Asserts `a` equals `b` to `tol` times b's largest magnitude (tests of the hand-written ops).
#[cfg(test)]
pub(crate) fn assert_close(a: &Tensor, b: &Tensor, tol: f32, what: &str) {
    let flat = |t: &Tensor| t.flatten_all().and_then(|t| t.to_vec1::<f32>()).expect("an f32 tensor");
    let (a, b) = (flat(a), flat(b));
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let scale = b.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-6);
    let err = a.iter().zip(&b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(err <= tol * scale, "{what}: max error {err} against scale {scale}");
}

/// Dot product with 8 independent partial sums, so the compiler can vectorise it.
#[inline]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}
