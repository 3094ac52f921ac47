//! Credit assignment at a glance: for each axis, the ground-truth event it is about (grasp,
//! release, placed, on peg, success) and the distance in steps from that event to the step where
//! the axis's per-step reward changes most (largest |g_t|), per episode and over the project:
//! one computation for the Inspect view, `fpl reward localize` and the experiment.

use std::collections::HashMap;

use crate::data::{EpisodeMeta, EventKind, Project};
use crate::reward::token_steps;

/// Where one axis puts its credit relative to its event, over the project's episodes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AxisLocalization {
    /// The event kind the axis is matched to ("on peg", "released", ...), if any.
    pub event: Option<String>,
    /// Episodes that have that event.
    pub n: usize,
    /// Mean of |peak step - event step| and of the signed difference (steps).
    pub mean_abs: f64,
    pub mean_signed: f64,
    /// Peak step minus event step, one per episode that has the event, sorted.
    pub offsets: Vec<i64>,
}

impl AxisLocalization {
    /// Share of the episodes with the event whose peak lies within `window` steps of it.
    pub fn share_within(&self, window: i64) -> Option<f64> {
        (!self.offsets.is_empty())
            .then(|| self.offsets.iter().filter(|d| d.abs() <= window).count() as f64 / self.offsets.len() as f64)
    }

    /// The offset at quantile `q` in [0, 1] (nearest rank over the sorted offsets).
    pub fn quantile(&self, q: f64) -> Option<i64> {
        let n = self.offsets.len();
        (n > 0).then(|| self.offsets[((n - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize])
    }

    /// The median offset: [`Self::quantile`] at 0.5.
    pub fn median_offset(&self) -> Option<i64> {
        self.quantile(0.5)
    }
}

/// The event an axis is matched to in one episode.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EventMatch {
    /// Observation index of the event.
    pub step: usize,
    /// "grasped", "released", "on peg", "placed" or "success".
    pub kind: &'static str,
    /// The object or peg ("right", "bread"); empty for success.
    pub object: String,
}

/// The movable objects of Object Rearrangement, as the episode events name them.
const OBJECTS: [&str; 2] = ["bread", "can"];

fn has_any(text: &str, words: &[&str]) -> bool {
    words.iter().any(|w| text.contains(w))
}

fn kind_label(kind: EventKind) -> &'static str {
    match kind {
        EventKind::Grasped => "grasped",
        EventKind::Released => "released",
        EventKind::OnPeg => "on peg",
        EventKind::EnteredTarget => "placed",
    }
}

/// The event an axis text is about in `meta` (its step and a label), by the words of the axis:
/// peg -> the nut on a peg; drop, gentle, careful, release -> a release; grasp, pick -> a grasp;
/// place, bread, can, order -> an object entering its target; speed, fast, quick, time, finish ->
/// the first success. An object named in the axis ("bread") picks that object's event.
pub fn matching_event(axis: &str, meta: &EpisodeMeta) -> Option<EventMatch> {
    let a = crate::axes::normalize(axis);
    let kind = if a.contains("peg") {
        Some(EventKind::OnPeg)
    } else if has_any(&a, &["drop", "gentl", "careful", "releas"]) {
        Some(EventKind::Released)
    } else if has_any(&a, &["grasp", "pick", "grab"]) {
        Some(EventKind::Grasped)
    } else if has_any(&a, &["place", "bread", "can", "order", "compartment"]) {
        Some(EventKind::EnteredTarget)
    } else {
        None
    };
    if let Some(kind) = kind {
        let named = |o: &str| a.contains(&o.to_lowercase());
        let of_kind = || meta.events.iter().filter(move |e| e.kind == kind);
        // An axis about one object ("can placed") is about that object's event only: an episode
        // where only the bread was placed has no "can placed" event. Otherwise (pegs: "right peg"
        // also moves when the nut lands on the left one) the first event of the kind counts.
        let e = if OBJECTS.iter().any(|o| a.contains(o)) {
            of_kind().find(|e| named(&e.object))?
        } else {
            of_kind().find(|e| named(&e.object)).or_else(|| of_kind().next())?
        };
        return Some(EventMatch { step: e.step, kind: kind_label(kind), object: e.object.clone() });
    }
    if has_any(&a, &["speed", "fast", "quick", "time", "finish", "slow"]) {
        return meta.first_success_step.map(|step| EventMatch { step, kind: "success", object: String::new() });
    }
    None
}

/// The step (of `steps`, one per token) where |g| is largest; `None` for an empty curve.
pub fn peak_step(g: &[f32], steps: &[usize]) -> Option<usize> {
    let (i, _) = g.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    steps.get(i).copied()
}

/// Signed distance (steps) from the event of `axis` to the peak of `g`, if the episode has one.
pub fn episode_offset(axis: &str, meta: &EpisodeMeta, g: &[f32], stride: usize) -> Option<(i64, EventMatch)> {
    let event = matching_event(axis, meta)?;
    let peak = peak_step(g, &token_steps(meta.len, stride))?;
    Some((peak as i64 - event.step as i64, event))
}

/// The localization of every axis over every episode of the project that has its event.
pub fn project_localization<S: std::hash::BuildHasher>(
    project: &Project,
    axes: &[String],
    curves: &HashMap<String, Vec<Vec<f32>>, S>,
    stride: usize,
) -> Vec<AxisLocalization> {
    axes.iter()
        .enumerate()
        .map(|(i, axis)| {
            let mut out = AxisLocalization::default();
            let (mut abs, mut signed) = (0.0, 0.0);
            for m in project.episodes() {
                let Some(g) = curves.get(&m.id).and_then(|c| c.get(i)) else { continue };
                if let Some((d, event)) = episode_offset(axis, m, g, stride) {
                    out.event.get_or_insert_with(|| event.kind.to_owned());
                    out.n += 1;
                    out.offsets.push(d);
                    abs += d.unsigned_abs() as f64;
                    signed += d as f64;
                }
            }
            out.offsets.sort_unstable();
            if out.n > 0 {
                out.mean_abs = abs / out.n as f64;
                out.mean_signed = signed / out.n as f64;
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{AxisLocalization, peak_step};

    #[test]
    fn share_and_median_of_the_offsets() {
        let l = AxisLocalization { offsets: vec![-30, -4, 0, 9, 11], n: 5, ..Default::default() };
        assert_eq!(l.share_within(10), Some(0.6));
        assert_eq!(l.median_offset(), Some(0));
        assert_eq!((l.quantile(0.0), l.quantile(0.25), l.quantile(1.0)), (Some(-30), Some(-4), Some(11)));
        let even = AxisLocalization { offsets: vec![-2, 3, 5, 8], n: 4, ..Default::default() };
        assert_eq!(even.median_offset(), even.quantile(0.5), "the table's median and its p50 agree");
        assert_eq!(AxisLocalization::default().share_within(10), None);
    }

    #[test]
    fn the_peak_is_the_largest_change_in_either_direction() {
        let steps = [0, 4, 8, 12, 13];
        assert_eq!(peak_step(&[0.1, -0.9, 0.5, 0.2, 0.0], &steps), Some(4));
        assert_eq!(peak_step(&[0.1, 0.2, 0.3, 0.95, -0.4], &steps), Some(12));
        assert_eq!(peak_step(&[], &steps), None);
    }
}
