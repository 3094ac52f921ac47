//! Which pair to label next: uniform over the episode pool, or most-uncertain first.

use std::collections::HashSet;

use crate::rng::Rng;

/// Chooses the next pair of episode ids to label.
pub trait PairSampler {
    /// The next pair from `pool` (episode ids) not in `done` (unordered pairs already labelled by
    /// this annotator); `None` when every pair is done.
    fn next_pair(&mut self, pool: &[String], done: &HashSet<(String, String)>) -> Option<(String, String)>;
}

/// The unordered key of a pair.
pub fn pair_key(a: &str, b: &str) -> (String, String) {
    if a <= b { (a.to_owned(), b.to_owned()) } else { (b.to_owned(), a.to_owned()) }
}

fn all_done(n: usize, done: &HashSet<(String, String)>) -> bool {
    n < 2 || done.len() >= n * (n - 1) / 2
}

/// Uniformly random pairs of distinct episodes, never one already done.
pub struct UniformSampler {
    rng: Rng,
}

impl UniformSampler {
    /// A sampler drawing from `seed`.
    pub fn new(seed: u64) -> Self {
        Self { rng: Rng::derive(seed, 0x5A3F_1E00) }
    }
}

impl PairSampler for UniformSampler {
    fn next_pair(&mut self, pool: &[String], done: &HashSet<(String, String)>) -> Option<(String, String)> {
        if all_done(pool.len(), done) {
            return None;
        }
        loop {
            let i = self.rng.below(pool.len());
            let mut j = self.rng.below(pool.len() - 1);
            if j >= i {
                j += 1;
            }
            if !done.contains(&pair_key(&pool[i], &pool[j])) {
                return Some((pool[i].clone(), pool[j].clone()));
            }
        }
    }
}

/// Most-uncertain first: among `candidates` random pairs, the one where `disagreement` (e.g. the
/// spread of an ensemble's or dropout's preference probabilities, summed over axes) is largest.
pub struct UncertaintySampler<F: FnMut(&str, &str) -> f32> {
    uniform: UniformSampler,
    candidates: usize,
    disagreement: F,
}

impl<F: FnMut(&str, &str) -> f32> UncertaintySampler<F> {
    /// A sampler scoring `candidates` random pairs per pick with `disagreement`.
    pub fn new(seed: u64, candidates: usize, disagreement: F) -> Self {
        Self { uniform: UniformSampler::new(seed), candidates: candidates.max(1), disagreement }
    }
}

impl<F: FnMut(&str, &str) -> f32> PairSampler for UncertaintySampler<F> {
    fn next_pair(&mut self, pool: &[String], done: &HashSet<(String, String)>) -> Option<(String, String)> {
        let mut best: Option<((String, String), f32)> = None;
        let mut seen = done.clone();
        for _ in 0..self.candidates {
            let Some((a, b)) = self.uniform.next_pair(pool, &seen) else { break };
            seen.insert(pair_key(&a, &b));
            let d = (self.disagreement)(&a, &b);
            if best.as_ref().is_none_or(|(_, bd)| d > *bd) {
                best = Some(((a, b), d));
            }
        }
        best.map(|(p, _)| p)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::{PairSampler, UncertaintySampler, UniformSampler, pair_key};

    #[test]
    fn uniform_never_repeats_and_ends() {
        let pool: Vec<String> = (0..5).map(|i| format!("e{i}")).collect();
        let mut s = UniformSampler::new(1);
        let mut done = HashSet::new();
        while let Some((a, b)) = s.next_pair(&pool, &done) {
            assert_ne!(a, b);
            assert!(done.insert(pair_key(&a, &b)), "repeated {a} {b}");
        }
        assert_eq!(done.len(), 10);
    }

    #[test]
    fn uncertainty_picks_the_most_disputed_candidate() {
        let pool: Vec<String> = (0..20).map(|i| format!("e{i:02}")).collect();
        // Pairs involving e07 are the most uncertain.
        let mut s = UncertaintySampler::new(2, 190, |a: &str, b: &str| f32::from(u8::from(a == "e07" || b == "e07")));
        let (a, b) = s.next_pair(&pool, &HashSet::new()).unwrap();
        assert!(a == "e07" || b == "e07");
    }
}
