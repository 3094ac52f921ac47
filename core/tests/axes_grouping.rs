//! Grouping suggestions with the real MiniLM embeddings and the lexical guard.
#![cfg(feature = "encoder")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::collections::HashMap;

use fpl_core::axes::{DEFAULT_THRESHOLD, Group, TextEncoder, normalize, suggest_groups};
use fpl_core::data::TaskKind;
use fpl_core::oracle::task_axes;

fn groups_for(texts: &[&str]) -> Vec<Group> {
    let enc = TextEncoder::load_default().unwrap();
    let norm: Vec<String> = texts.iter().map(|t| normalize(t)).collect();
    let refs: Vec<&str> = norm.iter().map(String::as_str).collect();
    let emb: HashMap<String, Vec<f32>> = norm.iter().cloned().zip(enc.embed(&refs).unwrap()).collect();
    let counted: Vec<(String, usize)> = norm.iter().map(|t| (t.clone(), 1)).collect();
    suggest_groups(&counted, &emb, DEFAULT_THRESHOLD)
}

fn same_group(groups: &[Group], a: &str, b: &str) -> bool {
    groups.iter().any(|g| g.phrasings.iter().any(|p| p == a) && g.phrasings.iter().any(|p| p == b))
}

#[test]
fn synonyms_group_and_opposites_and_objects_do_not() {
    let g =
        groups_for(&["speed", "fast", "how quickly it finishes", "left peg", "right peg", "carefulness", "slowness"]);
    assert!(same_group(&g, "speed", "fast"), "{g:?}");
    assert!(same_group(&g, "speed", "how quickly it finishes"), "{g:?}");
    assert!(!same_group(&g, "left peg", "right peg"), "{g:?}");
    assert!(!same_group(&g, "carefulness", "speed"), "{g:?}");
    assert!(!same_group(&g, "slowness", "speed"), "{g:?}");
}

#[test]
fn every_oracle_phrasing_lands_in_its_own_axis_group() {
    for task in [TaskKind::BimodalSquare, TaskKind::ObjectRearrangement] {
        let axes = task_axes(task);
        let texts: Vec<&str> = axes.iter().flat_map(|a| a.phrasings.iter().copied()).collect();
        let g = groups_for(&texts);
        assert_eq!(g.len(), axes.len(), "{task}: {g:#?}");
        for a in axes {
            for p in a.phrasings {
                assert!(
                    same_group(&g, a.phrasings[0], p),
                    "{task}: '{p}' should group with '{}': {g:#?}",
                    a.phrasings[0]
                );
            }
        }
    }
}
