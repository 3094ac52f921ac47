//! Per-step hand targets: straight segments, waits, and quadratic Bezier curves with a jittered
//! control point (the "smoothness noise" of the reference demos).

use crate::rng::Rng;

/// A queue of per-step targets `[x, y, z, grip]` built from segments.
#[derive(Clone, Debug, Default)]
pub struct Path {
    steps: Vec<[f64; 4]>,
    cursor: usize,
}

impl Path {
    /// The last target, or `fallback` if the path is empty.
    pub fn last(&self, fallback: [f64; 3]) -> [f64; 3] {
        self.steps.last().map_or(fallback, |s| [s[0], s[1], s[2]])
    }

    /// Holds `at` with the gripper `grip` for `n` steps.
    pub fn wait(&mut self, at: [f64; 3], grip: f64, n: usize) {
        self.steps.extend(std::iter::repeat_n([at[0], at[1], at[2], grip], n));
    }

    /// Moves in a straight line from `from` to `to` in `n` steps (the last step is `to`).
    pub fn line(&mut self, from: [f64; 3], to: [f64; 3], grip: f64, n: usize) {
        for k in 1..=n {
            let a = k as f64 / n as f64;
            self.steps.push([lerp(from[0], to[0], a), lerp(from[1], to[1], a), lerp(from[2], to[2], a), grip]);
        }
    }

    /// Moves along a quadratic Bezier from `from` to `to` in `n` steps, with the control point at
    /// the midpoint shifted by U(+/-`jitter_m`) in x and y.
    pub fn bezier(&mut self, from: [f64; 3], to: [f64; 3], grip: f64, n: usize, jitter_m: f64, rng: &mut Rng) {
        let mut c = [f64::midpoint(from[0], to[0]), f64::midpoint(from[1], to[1]), f64::midpoint(from[2], to[2])];
        c[0] += rng.uniform(-jitter_m, jitter_m);
        c[1] += rng.uniform(-jitter_m, jitter_m);
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let (a, b, d) = ((1.0 - s) * (1.0 - s), 2.0 * (1.0 - s) * s, s * s);
            self.steps.push([
                a * from[0] + b * c[0] + d * to[0],
                a * from[1] + b * c[1] + d * to[1],
                a * from[2] + b * c[2] + d * to[2],
                grip,
            ]);
        }
    }

    /// The next target, advancing the cursor.
    pub fn next_step(&mut self) -> Option<[f64; 4]> {
        let s = self.steps.get(self.cursor).copied();
        self.cursor += 1;
        s
    }

    /// Steps not yet taken.
    pub fn remaining(&self) -> usize {
        self.steps.len().saturating_sub(self.cursor)
    }

    /// Total steps in the path.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True if no segment was added.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// Converts a path step into an action.
pub(crate) fn to_action(s: [f64; 4]) -> [f32; 4] {
    s.map(|v| v as f32)
}
