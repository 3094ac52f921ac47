//! A small deterministic random number generator (`xoshiro256**` seeded through `SplitMix64`).
//!
//! Every random choice of the simulator, the experts and the oracles draws from this, so a seed
//! fixes the result on every platform (wasm included) and across dependency upgrades.

/// Deterministic generator; the same seed gives the same stream everywhere.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        let mut st = seed;
        Self { s: [splitmix(&mut st), splitmix(&mut st), splitmix(&mut st), splitmix(&mut st)] }
    }

    /// The generator's state (for a training snapshot); [`Self::from_state`] continues it.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// A generator that continues from `s`, a [`Self::state`].
    pub fn from_state(s: [u64; 4]) -> Self {
        Self { s }
    }

    /// A generator for a (seed, stream) pair: independent streams from one user seed.
    pub fn derive(seed: u64, stream: u64) -> Self {
        let mut st = seed ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        let mixed = splitmix(&mut st);
        Self::new(mixed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        unit_of(self.next_u64())
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Uniform integer in [0, n); 0 when n is 0.
    pub fn below(&mut self, n: usize) -> usize {
        below_of(self.next_u64(), n)
    }

    /// A standard normal sample (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let w1 = self.next_u64();
        normal_of(w1, self.next_u64())
    }
}

/// [`Rng::unit`] of the random word `w`. These `_of` functions turn words drawn earlier (one
/// draw each, two for a normal) into the same values the generator's methods give.
pub fn unit_of(w: u64) -> f64 {
    (w >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// [`Rng::below`] of the random word `w`.
pub fn below_of(w: u64, n: usize) -> usize {
    if n == 0 { 0 } else { (unit_of(w) * n as f64) as usize % n }
}

/// [`Rng::normal`] of the random words `w1`, `w2`, drawn in that order.
pub fn normal_of(w1: u64, w2: u64) -> f64 {
    let u1 = unit_of(w1).max(1e-300);
    let u2 = unit_of(w2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::Rng;

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let a: Vec<u64> = (0..8).scan(Rng::new(7), |r, _| Some(r.next_u64())).collect();
        let b: Vec<u64> = (0..8).scan(Rng::new(7), |r, _| Some(r.next_u64())).collect();
        let c: Vec<u64> = (0..8).scan(Rng::new(8), |r, _| Some(r.next_u64())).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn unit_is_uniform_enough() {
        let mut r = Rng::new(1);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| r.unit()).sum::<f64>() / f64::from(n);
        assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
        let mut r = Rng::new(2);
        let hits = (0..n).filter(|_| r.chance(0.3)).count();
        assert!((hits as f64 / f64::from(n) - 0.3).abs() < 0.01);
    }
}
