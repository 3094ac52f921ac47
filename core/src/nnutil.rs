//! Numeric kernels shared by the networks: a vectorisable exp and dot product.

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
