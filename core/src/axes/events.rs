//! Which ground-truth event of an episode an axis text is about, by the words of the axis: the
//! reference the localisation measures score against, and the step the simulated annotator marks.

use crate::data::{EpisodeMeta, EventKind};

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
pub const OBJECTS: [&str; 2] = ["bread", "can"];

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
    let a = super::normalize(axis);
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
        // The object's last event of the kind: the release that decides where it ends (not an
        // earlier one it was picked up again after), the entry into its compartment that holds.
        let e = if OBJECTS.iter().any(|o| a.contains(o)) {
            of_kind().rev().find(|e| named(&e.object))?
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
