//! How much of an axis's per-step reward is a ripple every episode shares: the share of the
//! curves' power that lies in their across-episode mean curve at periods under
//! [`PERIOD_STEPS`], over the first [`SPAN_STEPS`] steps. A position code whose fast channels
//! move phi at every token puts the same oscillation into every episode, in phase, whatever the
//! scene does; that oscillation is what this measures (a curve that follows each episode's own
//! events averages out of the mean).
//!
//! With g_e the token curve of episode e (tokens `stride` steps apart, the first N = SPAN / stride
//! of them) and m the mean of the g_e, the share is the power of m at DFT bins whose period is
//! under PERIOD steps, (1 / N) sum_k |M_k|^2 over those k (Parseval), over the mean power per
//! episode, mean_e sum_t g_e,t^2. A shared sinusoid of that period gives 1, a curve of
//! independent noise per episode about (share of such bins) / (episodes).

/// Oscillations faster than this (steps per period) count as a ripple.
pub const PERIOD_STEPS: usize = 64;

/// The steps measured from each episode's start.
pub const SPAN_STEPS: usize = 256;

/// The share of the power of `curves` (one axis, one token curve per episode, tokens `stride`
/// steps apart) in their mean curve at periods under [`PERIOD_STEPS`], over the first
/// [`SPAN_STEPS`] steps of the episodes that last that long. None when fewer than two episodes
/// last that long or the curves are all zeros.
pub fn shared_periodic_share<'a>(curves: impl IntoIterator<Item = &'a [f32]>, stride: usize) -> Option<f64> {
    let stride = stride.max(1);
    let n = SPAN_STEPS / stride;
    let mut mean = vec![0f64; n];
    let (mut episodes, mut power) = (0usize, 0f64);
    for g in curves.into_iter().filter(|g| g.len() >= n) {
        for (m, v) in mean.iter_mut().zip(&g[..n]) {
            *m += f64::from(*v);
        }
        power += g[..n].iter().map(|v| f64::from(*v).powi(2)).sum::<f64>();
        episodes += 1;
    }
    if episodes < 2 || n < 2 || power <= 0.0 {
        return None;
    }
    let e = episodes as f64;
    for m in &mut mean {
        *m /= e;
    }
    let mut fast = 0f64;
    for k in 1..n {
        // Bin k and bin n - k are the same frequency; its period in steps is n / min(k, n - k) tokens.
        let period_steps = (n * stride) as f64 / k.min(n - k) as f64;
        if period_steps >= PERIOD_STEPS as f64 {
            continue;
        }
        let (mut re, mut im) = (0f64, 0f64);
        for (t, m) in mean.iter().enumerate() {
            let a = -2.0 * std::f64::consts::PI * (k * t) as f64 / n as f64;
            re += m * a.cos();
            im += m * a.sin();
        }
        fast += (re * re + im * im) / n as f64;
    }
    Some(fast / (power / e))
}

/// [`shared_periodic_share`] of each of `n_axes` axes over every episode of `curves` (per episode,
/// one token curve per axis), in axis order.
pub fn axis_shares<S: std::hash::BuildHasher>(
    curves: &std::collections::HashMap<String, Vec<Vec<f32>>, S>,
    n_axes: usize,
    stride: usize,
) -> Vec<Option<f64>> {
    (0..n_axes)
        .map(|i| shared_periodic_share(curves.values().filter_map(|c| c.get(i).map(Vec::as_slice)), stride))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::shared_periodic_share;
    use crate::rng::Rng;

    /// 50 episodes of 80 tokens at stride 4 (the first 64 tokens are measured): a shared sine of
    /// period 8 tokens (32 steps, bin 8 of 64) of amplitude a, plus independent noise of standard
    /// deviation s per episode.
    fn curves(a: f64, s: f64, rng: &mut Rng) -> Vec<Vec<f32>> {
        (0..50)
            .map(|_| {
                (0..80u32)
                    .map(|t| {
                        let sine = a * (2.0 * std::f64::consts::PI * f64::from(t) / 8.0).sin();
                        (sine + s * rng.normal()) as f32
                    })
                    .collect()
            })
            .collect()
    }

    fn share(c: &[Vec<f32>]) -> f64 {
        shared_periodic_share(c.iter().map(Vec::as_slice), 4).unwrap()
    }

    #[test]
    fn a_shared_sine_is_all_ripple() {
        let c = curves(1.0, 0.0, &mut Rng::derive(1, 0));
        assert!((share(&c) - 1.0).abs() < 1e-9, "{}", share(&c));
    }

    /// The power of the sine is a^2 / 2 per token, the noise's s^2; the noise's own share of the
    /// mean curve is about (60 of 63 bins) s^2 / 50. With a = 1, s = 1: (0.5 + 0.0095) / 1.5.
    #[test]
    fn a_shared_sine_in_noise_gives_its_share_of_the_power() {
        let c = curves(1.0, 1.0, &mut Rng::derive(2, 0));
        let by_hand = (0.5 + 60.0 / 64.0 / 50.0) / 1.5;
        assert!((share(&c) - by_hand).abs() < 0.03, "{} against {by_hand}", share(&c));
    }

    #[test]
    fn independent_noise_is_about_none() {
        let c = curves(0.0, 1.0, &mut Rng::derive(3, 0));
        assert!(share(&c) < 0.04, "{}", share(&c));
    }

    /// A slow shared trend (one period over the span: 256 steps) is not a ripple.
    #[test]
    fn a_slow_shared_trend_is_not_counted() {
        let c: Vec<Vec<f32>> = (0..10)
            .map(|_| (0..64u32).map(|t| (2.0 * std::f64::consts::PI * f64::from(t) / 64.0).sin() as f32).collect())
            .collect();
        assert!(share(&c) < 1e-9, "{}", share(&c));
    }

    #[test]
    fn short_or_empty_sets_have_no_share() {
        let short = [vec![1.0f32; 10], vec![1.0; 10]];
        assert_eq!(shared_periodic_share(short.iter().map(Vec::as_slice), 4), None);
        let zeros = [vec![0.0f32; 64], vec![0.0; 64]];
        assert_eq!(shared_periodic_share(zeros.iter().map(Vec::as_slice), 4), None);
    }
}
