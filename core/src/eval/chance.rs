//! Chance levels for [`super::localization`], and the episodes a reward model was not trained on.
//!
//! Two reference predictors are scored by the same three measures as a model's curves, on the
//! same token steps (`token_steps(len, stride)`: every `stride`-th observation and the last), so
//! their rows read beside the model's:
//! - **timing-only**: per axis, the median step of its event over the *training* episodes (those
//!   in some training pair; [`split_by_pairs`]), taken as the peak of every episode. It is a g with
//!   all its mass on one token, the token step nearest that median (a model's peak is always a
//!   token step): its offset is that step minus the episode's event step, its event share 1 if
//!   that is within [`WINDOW`] of the event and 0 otherwise, its handling share 1 if the step lies
//!   in the right object's handling window only, 0 if in the other's only, 0.5 if in both or in
//!   neither (it says nothing about the object there). It knows when events usually happen and
//!   nothing of the episode.
//! - **uniform**: a g with equal mass on every token step. Its peak is any token step alike, so the
//!   chance its peak lies within `window` of the event is the share of the episode's token steps
//!   there; its event share is that share at [`WINDOW`]; its handling share is the right window's
//!   token steps over the two windows' (each window clipped to the episode, as a model's mass is).
//!
//! Both are averaged over the episodes with the axis's event, as the model's measures are.

use std::collections::HashSet;

use super::localization::{
    AxisLocalization, EpisodeMeasures, WINDOW, gather, handling_windows, localization_over, matching_event, mean,
};
use crate::data::{EpisodeMeta, PairRecord};
use crate::reward::token_steps;

/// `episodes` split into those named by some pair of `pairs` (the training episodes) and the
/// others (held out), each in episode order.
pub fn split_by_pairs<'e, 'p>(
    episodes: &'e [EpisodeMeta],
    pairs: impl IntoIterator<Item = &'p PairRecord>,
) -> (Vec<&'e EpisodeMeta>, Vec<&'e EpisodeMeta>) {
    let named: HashSet<&str> = pairs.into_iter().flat_map(|p| [p.a.as_str(), p.b.as_str()]).collect();
    episodes.iter().partition(|m| named.contains(m.id.as_str()))
}

/// Per axis, the median step of its event over `training` (the upper of the two middle steps for
/// an even count); `None` where no training episode has the event.
pub fn median_event_steps(training: &[&EpisodeMeta], axes: &[String]) -> Vec<Option<usize>> {
    axes.iter()
        .map(|axis| {
            let mut steps: Vec<usize> =
                training.iter().filter_map(|m| matching_event(axis, m)).map(|e| e.step).collect();
            steps.sort_unstable();
            steps.get(steps.len() / 2).copied()
        })
        .collect()
}

/// The token step of an episode of `len` steps nearest `step` (the earlier of two as near).
fn nearest_token_step(len: usize, stride: usize, step: usize) -> usize {
    token_steps(len, stride).into_iter().min_by_key(|s| s.abs_diff(step)).unwrap_or(0)
}

/// The timing-only predictor's measures of `meta` on `axis`, its peak at the token step nearest
/// `median` (see the module doc).
fn timing_measures(axis: &str, meta: &EpisodeMeta, median: usize, stride: usize) -> Option<EpisodeMeasures> {
    let event = matching_event(axis, meta)?;
    let at = nearest_token_step(meta.len, stride, median) as i64;
    let offset = at - event.step as i64;
    let event_share = Some(if offset.abs() <= WINDOW { 1.0 } else { 0.0 });
    let handling_share = handling_windows(axis, meta).map(|(right, other)| {
        let inside = |(from, to): (i64, i64)| (from..=to).contains(&at);
        match (inside(right), inside(other)) {
            (true, false) => 1.0,
            (false, true) => 0.0,
            _ => 0.5,
        }
    });
    Some(EpisodeMeasures { event, offset, event_share, handling_share })
}

/// The timing-only predictor over `episodes`, per axis at `medians` (from
/// [`median_event_steps`] of the training episodes): an [`AxisLocalization`] like a model's.
pub fn timing_only(
    episodes: &[&EpisodeMeta],
    axes: &[String],
    medians: &[Option<usize>],
    stride: usize,
) -> Vec<AxisLocalization> {
    axes.iter()
        .zip(medians)
        .map(|(axis, median)| match median {
            Some(at) => gather(episodes.iter().filter_map(|m| timing_measures(axis, m, *at, stride))),
            None => AxisLocalization::default(),
        })
        .collect()
}

/// The uniform chance of one axis: the means over the episodes with its event.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct UniformChance {
    /// The event kind the axis is matched to, if any episode has it.
    pub event: Option<String>,
    /// Episodes with the event.
    pub n: usize,
    /// The chance that the peak lies within the window asked for (the token steps' share there).
    pub peak_within: Option<f64>,
    /// The share of the mass within [`WINDOW`] steps of the event.
    pub event_share: Option<f64>,
    /// The share of the two handling windows' mass in the right object's.
    pub handling_share: Option<f64>,
    /// Episodes with a handling share (the axis is about one object and both were handled).
    pub handling_n: usize,
}

/// The uniform chance of every axis over `episodes`, the peak's at `window` steps.
pub fn uniform_chance(episodes: &[&EpisodeMeta], axes: &[String], stride: usize, window: i64) -> Vec<UniformChance> {
    axes.iter()
        .map(|axis| {
            let (mut event, mut peak, mut near, mut handling) = (None, Vec::new(), Vec::new(), Vec::new());
            for m in episodes {
                let Some(e) = matching_event(axis, m) else { continue };
                event.get_or_insert_with(|| e.kind.to_owned());
                let steps = token_steps(m.len, stride);
                let count =
                    |(from, to): (i64, i64)| steps.iter().filter(|s| (from..=to).contains(&(**s as i64))).count();
                let at = e.step as i64;
                peak.push(count((at - window, at + window)) as f64 / steps.len() as f64);
                near.push(count((at - WINDOW, at + WINDOW)) as f64 / steps.len() as f64);
                if let Some((right, other)) = handling_windows(axis, m) {
                    let (own, other) = (count(right), count(other));
                    if own + other > 0 {
                        handling.push(own as f64 / (own + other) as f64);
                    }
                }
            }
            UniformChance {
                event,
                n: peak.len(),
                peak_within: mean(&peak),
                event_share: mean(&near),
                handling_share: mean(&handling),
                handling_n: handling.len(),
            }
        })
        .collect()
}

/// The reference rows of one set of episodes: the timing-only predictor and the uniform chance.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChanceLevels {
    /// Per axis, the timing-only predictor's median event step over the training episodes.
    pub medians: Vec<Option<usize>>,
    /// Per axis, the timing-only predictor's measures.
    pub timing: Vec<AxisLocalization>,
    /// Per axis, the uniform chance.
    pub uniform: Vec<UniformChance>,
}

/// [`ChanceLevels`] of `episodes`, the timing-only predictor's medians from `training` (never from
/// the episodes scored, unless they are training episodes themselves), the peak's at `window`.
pub fn chance_levels(
    episodes: &[&EpisodeMeta],
    training: &[&EpisodeMeta],
    axes: &[String],
    stride: usize,
    window: i64,
) -> ChanceLevels {
    let medians = median_event_steps(training, axes);
    let timing = timing_only(episodes, axes, &medians, stride);
    ChanceLevels { uniform: uniform_chance(episodes, axes, stride, window), timing, medians }
}

/// A model's localization and its chance levels on one set of episodes ("all" or "held-out").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scored {
    /// Episodes in the set.
    pub episodes: usize,
    /// The model's measures, per axis.
    pub model: Vec<AxisLocalization>,
    /// The reference rows.
    pub chance: ChanceLevels,
}

/// [`Scored`] for `episodes` and a model's `curves` (one per axis, `stride` steps apart); the
/// chance levels are over the episodes that have curves, as the model's measures are.
pub fn scored<S: std::hash::BuildHasher>(
    episodes: &[&EpisodeMeta],
    training: &[&EpisodeMeta],
    axes: &[String],
    curves: &std::collections::HashMap<String, Vec<Vec<f32>>, S>,
    stride: usize,
    window: i64,
) -> Scored {
    let with_curves: Vec<&EpisodeMeta> = episodes.iter().copied().filter(|m| curves.contains_key(&m.id)).collect();
    Scored {
        episodes: episodes.len(),
        model: localization_over(episodes, axes, curves, stride),
        chance: chance_levels(&with_curves, training, axes, stride, window),
    }
}

#[cfg(test)]
mod tests {
    use super::{median_event_steps, split_by_pairs, timing_only, uniform_chance};
    use crate::data::{
        AxisLabel, EpisodeMeta, Event, EventKind, Outcome, PairRecord, RearrangeOutcome, Source, StoreEntry, TaskKind,
        Verdict, active_pairs,
    };

    /// A rearrangement episode `id` of `len` steps with `events` (kind, step, object).
    fn episode(id: &str, len: usize, events: &[(EventKind, usize, &str)]) -> EpisodeMeta {
        EpisodeMeta {
            len,
            obs_dim: 29,
            action_dim: 4,
            n_bodies: 0,
            success: false,
            outcome: Outcome::Rearrangement(RearrangeOutcome {
                bread_placed: false,
                can_placed: false,
                order: 0,
                bread_drop: 0,
                can_drop: 0,
            }),
            first_success_step: None,
            events: events
                .iter()
                .map(|&(kind, step, object)| Event { step, kind, object: object.into(), height_m: None })
                .collect(),
            ..EpisodeMeta::new(id.into(), TaskKind::ObjectRearrangement, Source::Demo)
        }
    }

    use EventKind::{EnteredTarget as Placed, Grasped, Released};

    /// An episode where the can is grasped, released and placed at `placed`, and the bread is
    /// handled from `bread.0` to `bread.1`.
    fn can_placed_at(id: &str, can: (usize, usize), placed: usize, bread: (usize, usize)) -> EpisodeMeta {
        episode(
            id,
            120,
            &[
                (Grasped, can.0, "can"),
                (Released, can.1, "can"),
                (Placed, placed, "can"),
                (Grasped, bread.0, "bread"),
                (Released, bread.1, "bread"),
            ],
        )
    }

    #[test]
    fn the_timing_only_predictor_on_hand_built_episodes() {
        let axes = vec!["can placed".to_owned()];
        // Training: the can placed at 70, 33 and 53 (and one episode without it): median 53.
        let train = [
            can_placed_at("t0", (50, 68), 70, (90, 110)),
            can_placed_at("t1", (10, 31), 33, (60, 80)),
            can_placed_at("t2", (30, 51), 53, (70, 90)),
            episode("t3", 120, &[(Grasped, 20, "bread")]),
        ];
        let train: Vec<&EpisodeMeta> = train.iter().collect();
        assert_eq!(median_event_steps(&train, &axes), vec![Some(53)]);
        // Scored on three other episodes, stride 4: the predicted peak is the token step nearest
        // 53, i.e. 52. Placements at 45, 63 and 30: offsets 52-45 = +7, 52-63 = -11 (one step
        // outside +/-10, though 53 would be inside), 52-30 = +22; peak within 10: 1 of 3.
        // Event share: 1 (|7| <= 10), 0, 0: mean 1/3.
        // Handling windows (grasp - 10 .. release + 10):
        //   e0: can 20..53, bread 40..80: 52 in both       -> 0.5
        //   e1: can 30..70, bread 0..40: 52 in the can's   -> 1
        //   e2: can -5..38, bread 50..100: 52 in the bread's -> 0
        // mean (0.5 + 1 + 0) / 3 = 0.5.
        let scored = [
            can_placed_at("e0", (30, 43), 45, (50, 70)),
            can_placed_at("e1", (40, 60), 63, (10, 30)),
            can_placed_at("e2", (5, 28), 30, (60, 90)),
            episode("e3", 120, &[(Grasped, 20, "can")]),
        ];
        let scored: Vec<&EpisodeMeta> = scored.iter().collect();
        let l = &timing_only(&scored, &axes, &[Some(53)], 4)[0];
        assert_eq!((l.event.as_deref(), l.n), (Some("placed"), 3));
        assert_eq!(l.offsets, vec![-11, 7, 22]);
        assert!((l.share_within(10).unwrap() - 1.0 / 3.0).abs() < 1e-12, "{l:?}");
        assert!((l.mean_event_share().unwrap() - 1.0 / 3.0).abs() < 1e-12, "{l:?}");
        assert_eq!(l.handling_shares, vec![0.5, 1.0, 0.0]);
        // Neither window: the bread handled 0..20 (window -10..30), the can 80..100 (70..110).
        let neither = can_placed_at("n", (80, 100), 102, (0, 20));
        assert_eq!(timing_only(&[&neither], &axes, &[Some(53)], 4)[0].handling_shares, vec![0.5]);
        // No training episode with the event: no prediction.
        assert_eq!(timing_only(&scored, &axes, &[None], 4)[0].n, 0);
    }

    #[test]
    fn uniform_chance_on_a_hand_built_episode() {
        // 98 steps at stride 4: tokens 0, 4, ..., 96 and the last step 98, 26 of them.
        // Bread grasped 10, released 30, placed 32 (window 0..40); can grasped 50, released 90
        // (window 40..100).
        let m = episode(
            "u",
            98,
            &[
                (Grasped, 10, "bread"),
                (Released, 30, "bread"),
                (Placed, 32, "bread"),
                (Grasped, 50, "can"),
                (Released, 90, "can"),
            ],
        );
        let axes = vec!["bread placed".to_owned(), "can dropped".to_owned()];
        let u = uniform_chance(&[&m], &axes, 4, 3);
        // Bread placed at 32: +/-10 holds tokens 24, 28, 32, 36, 40 (5 of 26); +/-3 only 32.
        // Handling: the bread's window holds 0..=40 (11 tokens), the can's 40..=96 and 98 (16).
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
        assert!(close(u[0].event_share, 5.0 / 26.0), "{u:?}");
        assert!(close(u[0].peak_within, 1.0 / 26.0), "{u:?}");
        assert!(close(u[0].handling_share, 11.0 / 27.0), "{u:?}");
        // The can's release at 90: +/-10 holds 80, 84, 88, 92, 96, 98 (6 of 26); +/-3 holds 88
        // and 92 (2); the right object is the can: 16 / 27.
        assert!(close(u[1].event_share, 6.0 / 26.0), "{u:?}");
        assert!(close(u[1].peak_within, 2.0 / 26.0), "{u:?}");
        assert!(close(u[1].handling_share, 16.0 / 27.0), "{u:?}");
        assert_eq!((u[1].n, u[1].handling_n, u[1].event.as_deref()), (1, 1, Some("released")));
    }

    fn pair(id: &str, a: &str, b: &str) -> StoreEntry {
        StoreEntry::Pair(PairRecord {
            id: id.into(),
            annotator: "x".into(),
            a: a.into(),
            b: b.into(),
            started_unix_ms: 0,
            ended_unix_ms: 0,
            labels: vec![AxisLabel { axis: "speed".into(), verdict: Verdict::A, seconds: 1.0, marks: Vec::new() }],
            submission: String::new(),
            content: Vec::new(),
        })
    }

    #[test]
    fn the_held_out_split_excludes_exactly_the_episodes_in_pairs() {
        let episodes: Vec<EpisodeMeta> = (0..6).map(|i| episode(&format!("e{i}"), 50, &[])).collect();
        let entries = vec![
            pair("p-1", "e0", "e1"),
            pair("p-2", "e1", "e4"),
            pair("p-3", "e2", "e3"),
            StoreEntry::Retract { id: "r-1".into(), retracts: "p-3".into(), annotator: "x".into(), at_unix_ms: 0 },
        ];
        let (train, held) = split_by_pairs(&episodes, active_pairs(&entries));
        let ids = |v: &[&EpisodeMeta]| v.iter().map(|m| m.id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&train), ["e0", "e1", "e4"]);
        assert_eq!(ids(&held), ["e2", "e3", "e5"], "a retracted pair's episodes are held out");
    }
}
