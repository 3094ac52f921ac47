//! Per-demo timing of a scripted expert, so that no event happens at a fixed step across demos:
//! each demo has its own pace (the whole demo faster or slower), each motion phase's length
//! follows the distance it covers, every phase gets its own noise, and a phase is now and then
//! followed by a short pause. Holds that give the gripper time to close or open are never
//! shortened.

use crate::rng::Rng;

/// The range of a demo's pace (a factor on every phase's length).
const PACE: (f64, f64) = (0.85, 1.2);
/// The range of a phase's own noise (a factor on its length).
const NOISE: (f64, f64) = (0.8, 1.25);
/// The chance that a phase is followed by a pause, and the pause's length range (steps).
const PAUSE_CHANCE: f64 = 0.12;
const PAUSE_STEPS: (f64, f64) = (4.0, 20.0);

/// Draws phase lengths for one demo.
#[derive(Clone, Debug)]
pub struct Pace {
    pace: f64,
}

impl Pace {
    /// A demo's pace, drawn from `rng`.
    pub fn sample(rng: &mut Rng) -> Self {
        Self { pace: rng.uniform(PACE.0, PACE.1) }
    }

    /// A motion of `base` steps at its nominal distance `nominal_m`, here covering `dist_m`: the
    /// length grows with the distance (0.4 of it fixed, 0.6 proportional), times the demo's pace
    /// and the phase's noise; at least half of `base` and at least 1.
    pub fn motion(&self, base: f64, dist_m: f64, nominal_m: f64, rng: &mut Rng) -> usize {
        let d = if nominal_m > 0.0 { (dist_m / nominal_m).clamp(0.3, 2.0) } else { 1.0 };
        let n = base * (0.4 + 0.6 * d) * self.pace * rng.uniform(NOISE.0, NOISE.1);
        n.max(0.5 * base).max(1.0).round() as usize
    }

    /// A wait or fixed-length phase of `base` steps, times the pace and the noise.
    pub fn phase(&self, base: f64, rng: &mut Rng) -> usize {
        (base * self.pace * rng.uniform(NOISE.0, NOISE.1)).round() as usize
    }

    /// A hold of `base` steps that lets the gripper close or open: longer by up to 30%, never
    /// shorter (and at least 1).
    pub fn hold(&self, base: f64, rng: &mut Rng) -> usize {
        (base * self.pace.max(1.0) * rng.uniform(1.0, 1.3)).round().max(1.0) as usize
    }

    /// Steps of the pause after a phase: none most of the time.
    pub fn pause(rng: &mut Rng) -> usize {
        if rng.chance(PAUSE_CHANCE) { rng.uniform(PAUSE_STEPS.0, PAUSE_STEPS.1).round() as usize } else { 0 }
    }
}

/// Euclidean distance of two points.
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::{Pace, dist};
    use crate::rng::Rng;

    #[test]
    fn lengths_follow_distance_and_holds_never_shrink() {
        let mut rng = Rng::new(3);
        for _ in 0..200 {
            let p = Pace::sample(&mut rng);
            let near = p.motion(20.0, 0.1, 0.4, &mut rng);
            assert!(near >= 10, "at least half the base: {near}");
            assert!(p.hold(12.0, &mut rng) >= 12);
            assert!(Pace::pause(&mut rng) <= 20);
        }
        // Far motions take longer on average than near ones.
        let p = Pace { pace: 1.0 };
        let mean = |d: f64, rng: &mut Rng| (0..400).map(|_| p.motion(20.0, d, 0.4, rng) as f64).sum::<f64>() / 400.0;
        let (near, far) = (mean(0.2, &mut rng), mean(0.8, &mut rng));
        assert!(far > near + 10.0, "near {near}, far {far}");
        assert!((dist([0.0, 0.0, 0.0], [3.0, 4.0, 0.0]) - 5.0).abs() < 1e-12);
    }
}
