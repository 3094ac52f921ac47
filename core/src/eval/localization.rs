//! Credit assignment at a glance: for each axis, the ground-truth event it is about (grasp,
//! release, placed, on peg, success), and per episode that has it three measures of where the
//! axis's per-step reward g puts its mass: (a) the offset in steps from the event to the largest
//! |g_t|; (b) the share of sum |g_t| within [`WINDOW`] steps of the event; (c) for an axis about
//! one object, the share of the |g| mass in the two objects' handling windows (first grasp - 10 to
//! last release + 10) that falls in the right object's. One computation for the Inspect view,
//! `fpl reward localize` and the experiment; [`super::chance`] scores the chance levels the same way.

use std::collections::HashMap;

use crate::axes::OBJECTS;
pub use crate::axes::{EventMatch, matching_event};
use crate::data::{EpisodeMeta, EventKind, Project};
use crate::reward::token_steps;

/// Steps either side of an event (and of a handling) that count as "at" it.
pub const WINDOW: i64 = 10;

/// Where one axis puts its credit relative to its event, over the project's episodes.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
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
    /// Per episode with the event (in episode order): the share of sum |g| within [`WINDOW`]
    /// steps of it (none where g is all zeros).
    pub event_shares: Vec<f64>,
    /// Per episode where both objects were handled (an axis about one object only): the share of
    /// the |g| mass in the two handling windows that lies in the right object's.
    pub handling_shares: Vec<f64>,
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

    /// Mean of [`Self::event_shares`].
    pub fn mean_event_share(&self) -> Option<f64> {
        mean(&self.event_shares)
    }

    /// Mean of [`Self::handling_shares`].
    pub fn mean_handling_share(&self) -> Option<f64> {
        mean(&self.handling_shares)
    }
}

/// The mean of `v` (None when empty).
pub(super) fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The step (of `steps`, one per token) where |g| is largest; `None` for an empty curve.
pub fn peak_step(g: &[f32], steps: &[usize]) -> Option<usize> {
    let (i, _) = g.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    steps.get(i).copied()
}

/// Steps [from, to] during which `object` was handled in `meta`: its first grasp - [`WINDOW`] to
/// its last release after that + [`WINDOW`] (the episode's end if it is never let go).
pub fn handling_window(meta: &EpisodeMeta, object: &str) -> Option<(i64, i64)> {
    let of = |k: EventKind| meta.events.iter().filter(move |e| e.kind == k && e.object == object);
    let grasp = of(EventKind::Grasped).next()?.step as i64;
    let release =
        of(EventKind::Released).rev().find(|e| e.step as i64 >= grasp).map_or(meta.len as i64, |e| e.step as i64);
    Some((grasp - WINDOW, release + WINDOW))
}

/// Sum of |g| over the tokens whose step lies in [from, to].
fn mass_in(g: &[f32], steps: &[usize], (from, to): (i64, i64)) -> f64 {
    g.iter().zip(steps).filter(|(_, s)| (from..=to).contains(&(**s as i64))).map(|(v, _)| f64::from(v.abs())).sum()
}

/// The three measures of one episode on one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeMeasures {
    pub event: EventMatch,
    /// (a) peak step - event step.
    pub offset: i64,
    /// (b) share of sum |g| within [`WINDOW`] of the event; None where g is all zeros.
    pub event_share: Option<f64>,
    /// (c) share of the two objects' handling-window mass in the right object's; None unless the
    /// axis is about one object and both were handled (and g has mass there).
    pub handling_share: Option<f64>,
}

/// [`EpisodeMeasures`] of `g` (one value per token, `stride` steps apart) for `axis` in `meta`,
/// if the episode has the axis's event.
pub fn episode_measures(axis: &str, meta: &EpisodeMeta, g: &[f32], stride: usize) -> Option<EpisodeMeasures> {
    let event = matching_event(axis, meta)?;
    let steps = token_steps(meta.len, stride);
    let offset = peak_step(g, &steps)? as i64 - event.step as i64;
    let total: f64 = g.iter().map(|v| f64::from(v.abs())).sum();
    let at = event.step as i64;
    let event_share = (total > 0.0).then(|| mass_in(g, &steps, (at - WINDOW, at + WINDOW)) / total);
    let handling_share = handling_windows(axis, meta).and_then(|(right, other)| {
        let (own, other) = (mass_in(g, &steps, right), mass_in(g, &steps, other));
        (own + other > 0.0).then(|| own / (own + other))
    });
    Some(EpisodeMeasures { event, offset, event_share, handling_share })
}

/// The handling windows of the object `axis` is about and of the other one, where the axis names
/// one object and both were handled in `meta`.
pub(crate) fn handling_windows(axis: &str, meta: &EpisodeMeta) -> Option<((i64, i64), (i64, i64))> {
    let a = crate::axes::normalize(axis);
    let right = OBJECTS.iter().position(|o| a.contains(o))?;
    Some((handling_window(meta, OBJECTS[right])?, handling_window(meta, OBJECTS[1 - right])?))
}

/// The localization of every axis over every episode of the project that has its event.
pub fn project_localization<S: std::hash::BuildHasher>(
    project: &Project,
    axes: &[String],
    curves: &HashMap<String, Vec<Vec<f32>>, S>,
    stride: usize,
) -> Vec<AxisLocalization> {
    localization_over(&project.episodes().iter().collect::<Vec<_>>(), axes, curves, stride)
}

/// The localization of every axis over those of `episodes` that have its event (and a curve).
pub fn localization_over<S: std::hash::BuildHasher>(
    episodes: &[&EpisodeMeta],
    axes: &[String],
    curves: &HashMap<String, Vec<Vec<f32>>, S>,
    stride: usize,
) -> Vec<AxisLocalization> {
    axes.iter()
        .enumerate()
        .map(|(i, axis)| {
            gather(episodes.iter().filter_map(|m| {
                let g = curves.get(&m.id).and_then(|c| c.get(i))?;
                episode_measures(axis, m, g, stride)
            }))
        })
        .collect()
}

/// One axis's [`AxisLocalization`] from the measures of its episodes, in episode order.
pub(crate) fn gather(measures: impl IntoIterator<Item = EpisodeMeasures>) -> AxisLocalization {
    let mut out = AxisLocalization::default();
    let (mut abs, mut signed) = (0.0, 0.0);
    for e in measures {
        out.event.get_or_insert_with(|| e.event.kind.to_owned());
        out.n += 1;
        out.offsets.push(e.offset);
        abs += e.offset.unsigned_abs() as f64;
        signed += e.offset as f64;
        out.event_shares.extend(e.event_share);
        out.handling_shares.extend(e.handling_share);
    }
    out.offsets.sort_unstable();
    if out.n > 0 {
        out.mean_abs = abs / out.n as f64;
        out.mean_signed = signed / out.n as f64;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{AxisLocalization, episode_measures, handling_window, peak_step};
    use crate::data::{EpisodeMeta, Event, EventKind, Outcome, RearrangeOutcome, Source, TaskKind};

    fn event(step: usize, kind: EventKind, object: &str) -> Event {
        Event { step, kind, object: object.into(), height_m: None }
    }

    /// A 100-step rearrangement episode: bread grasped at 10, released at 30 (placed at 32); can
    /// grasped at 50, put down at 70, grasped again at 75 and released at 90 (never placed).
    fn meta() -> EpisodeMeta {
        EpisodeMeta {
            len: 100,
            obs_dim: 29,
            action_dim: 4,
            n_bodies: 0,
            success: false,
            outcome: Outcome::Rearrangement(RearrangeOutcome {
                bread_placed: true,
                can_placed: false,
                order: 1,
                bread_drop: 1,
                can_drop: 0,
            }),
            first_success_step: None,
            events: vec![
                event(10, EventKind::Grasped, "bread"),
                event(30, EventKind::Released, "bread"),
                event(32, EventKind::EnteredTarget, "bread"),
                event(50, EventKind::Grasped, "can"),
                event(70, EventKind::Released, "can"),
                event(75, EventKind::Grasped, "can"),
                event(90, EventKind::Released, "can"),
            ],
            ..EpisodeMeta::new("e".into(), TaskKind::ObjectRearrangement, Source::Demo)
        }
    }

    #[test]
    fn the_three_measures_of_a_known_curve() {
        let m = meta();
        // Stride 4: tokens at steps 0, 4, ..., 100 (26 tokens).
        let mut g = vec![0f32; 26];
        g[8] = 3.0; // step 32, the bread's placement: the peak
        g[6] = -1.0; // step 24, within 10 of it
        g[15] = 0.5; // step 60, inside the can's handling window
        g[24] = 0.5; // step 96, inside the can's window too (release 90 + 10)
        let e = episode_measures("bread placed", &m, &g, 4).unwrap();
        assert_eq!((e.event.step, e.event.kind, e.offset), (32, "placed", 0));
        assert!((e.event_share.unwrap() - 4.0 / 5.0).abs() < 1e-9, "{e:?}");
        // Bread window 0..40 holds 4.0, the can's 40..100 holds 1.0.
        assert_eq!(handling_window(&m, "bread"), Some((0, 40)));
        assert_eq!(handling_window(&m, "can"), Some((40, 100)));
        assert!((e.handling_share.unwrap() - 0.8).abs() < 1e-9, "{e:?}");

        // "can dropped" is about the can's last release (90), not the first (70).
        let e = episode_measures("can dropped", &m, &g, 4).unwrap();
        assert_eq!((e.event.step, e.event.kind), (90, "released"));
        assert_eq!(e.offset, 32 - 90);
        assert!((e.event_share.unwrap() - 0.5 / 5.0).abs() < 1e-9, "only step 96 is within 10 of 90");
        assert!((e.handling_share.unwrap() - 0.2).abs() < 1e-9);

        // No placement of the can: no measures; an axis about no object has no handling share.
        assert_eq!(episode_measures("can placed", &m, &g, 4), None);
        let e = episode_measures("careful release", &m, &g, 4).unwrap();
        assert_eq!(e.handling_share, None);
        // A flat curve has no mass to share.
        assert_eq!(episode_measures("bread placed", &m, &[0.0; 26], 4).unwrap().event_share, None);
    }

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
