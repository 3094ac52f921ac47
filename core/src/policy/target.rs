//! Steering targets: one value per policy axis, in standard deviations of the dataset's scores.

use crate::axes::normalize;
use crate::{Error, Result};

/// The largest |target| accepted; farther out there is no data and the policy extrapolates.
pub const MAX_SIGMA: f32 = 5.0;

/// Quantile of the dataset's standardised scores the automatic target picks per axis.
pub const AUTO_QUANTILE: f64 = 0.9;

/// A conditioning target, aligned with the policy's axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    pub values: Vec<f32>,
}

impl Target {
    /// All axes at 0 (the dataset's mean).
    pub fn zero(n_axes: usize) -> Self {
        Self { values: vec![0.0; n_axes] }
    }

    /// Parses `"speed=1.5, right peg=-1"`; unnamed axes stay 0. `resolve` maps a phrasing to an
    /// axis index (exact names are tried first). Errors name the unknown axis and list the known
    /// ones; values outside [-5, 5] are refused.
    pub fn parse(text: &str, axes: &[String], resolve: &dyn Fn(&str) -> Option<usize>) -> Result<Self> {
        let mut values = vec![0.0; axes.len()];
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let Some((name, value)) = part.rsplit_once('=') else {
                return Err(Error::Invalid(format!("target '{part}': expected AXIS=VALUE (e.g. speed=1.5)")));
            };
            let key = normalize(name);
            let idx = axes.iter().position(|a| normalize(a) == key).or_else(|| resolve(&key)).ok_or_else(|| {
                Error::Invalid(format!(
                    "target axis '{}' is not one the policy was trained on (its axes: {})",
                    name.trim(),
                    axes.join(", ")
                ))
            })?;
            let v: f32 = value
                .trim()
                .parse()
                .map_err(|_| Error::Invalid(format!("target '{part}': '{}' is not a number", value.trim())))?;
            if !v.is_finite() || v.abs() > MAX_SIGMA {
                return Err(Error::Invalid(format!(
                    "target '{part}': {v} sigma is outside [-{MAX_SIGMA}, {MAX_SIGMA}], where the data has \
                     no episodes to learn from"
                )));
            }
            values[idx] = v;
        }
        Ok(Self { values })
    }

    /// Per axis, the [`AUTO_QUANTILE`] quantile of the standardised scores of the dataset
    /// (`scores[episode][axis]`): "as good as the best tenth of the data on every axis".
    pub fn auto(scores: &[Vec<f32>], n_axes: usize) -> Self {
        Self::quantiles(scores, &vec![AUTO_QUANTILE; n_axes])
    }

    /// Per axis a, the `q[a]` quantile of the standardised scores of the dataset: a target that
    /// stays where the data has episodes (the policy interpolates between the values it was
    /// trained on; far outside them it extrapolates, and the nut lands beside the peg).
    pub fn quantiles(scores: &[Vec<f32>], q: &[f64]) -> Self {
        let values = q
            .iter()
            .enumerate()
            .map(|(a, &q)| quantile(&scores.iter().filter_map(|s| s.get(a).copied()).collect::<Vec<_>>(), q))
            .collect();
        Self { values }
    }

    /// `axis=value` pairs for display and for episode metadata.
    pub fn describe(&self, axes: &[String]) -> String {
        axes.iter().zip(&self.values).map(|(a, v)| format!("{a}={v:+.2}")).collect::<Vec<_>>().join(", ")
    }
}

/// The `q` quantile of `values` (the nearest rank; `q` clamped to [0, 1]); 0 when empty.
pub fn quantile(values: &[f32], q: f64) -> f32 {
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    match v.len() {
        0 => 0.0,
        n => v[((q.clamp(0.0, 1.0) * (n - 1) as f64).round() as usize).min(n - 1)],
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    fn axes() -> Vec<String> {
        vec!["speed".into(), "right peg".into()]
    }

    #[test]
    fn parses_and_refuses() {
        let none = |_: &str| None;
        let t = Target::parse("speed=1.5, Right Peg = -1", &axes(), &none).unwrap();
        assert_eq!(t.values, vec![1.5, -1.0]);
        let e = Target::parse("quickness=1", &axes(), &none).unwrap_err().to_string();
        assert!(e.contains("quickness") && e.contains("speed, right peg"), "{e}");
        let e = Target::parse("speed=7", &axes(), &none).unwrap_err().to_string();
        assert!(e.contains("outside"), "{e}");
        assert!(Target::parse("speed", &axes(), &none).is_err());
        let syn = |s: &str| (s == "quickness").then_some(0);
        assert_eq!(Target::parse("quickness=2", &axes(), &syn).unwrap().values, vec![2.0, 0.0]);
    }

    #[test]
    fn auto_is_the_upper_decile() {
        let scores: Vec<Vec<f32>> = (0..11).map(|i| vec![i as f32, -(i as f32)]).collect();
        assert_eq!(Target::auto(&scores, 2).values, vec![9.0, -1.0]);
        assert_eq!(Target::quantiles(&scores, &[0.1, 0.5]).values, vec![1.0, -5.0]);
    }
}
