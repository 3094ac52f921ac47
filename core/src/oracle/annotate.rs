//! Oracle labelling of a project: seeded uniform pairs, each labelled and appended to the store.

use std::collections::HashSet;

use super::{Oracle, PairSampler, UniformSampler, sampler_key};
use crate::data::{PairRecord, PreferenceStore, Project, now_unix_ms};
use crate::{Error, Result};

/// Appends `n` pairs drawn uniformly (seeded) from `pool`, labelled by `oracle`; a pair the
/// annotator already labelled is not drawn again. Returns the pairs added.
pub fn annotate(project: &Project, pool: &[String], oracle: &mut Oracle, n: usize, seed: u64) -> Result<usize> {
    annotate_with(project, pool, oracle, n, &mut UniformSampler::new(seed), &mut |_| {})
}

/// [`annotate`] with pairs from `sampler` (uniform, or most-uncertain first), calling `on_pair`
/// with each stored pair (progress bars, counts).
pub fn annotate_with(
    project: &Project,
    pool: &[String],
    oracle: &mut Oracle,
    n: usize,
    sampler: &mut dyn PairSampler,
    on_pair: &mut dyn FnMut(&PairRecord),
) -> Result<usize> {
    let mut store = PreferenceStore::open(&project.prefs_path())?;
    let annotator = oracle.annotator_id();
    let mut done: HashSet<(String, String)> =
        store.active_pairs().iter().filter(|p| p.annotator == annotator).map(|p| sampler_key(&p.a, &p.b)).collect();
    let mut added = 0;
    for _ in 0..n {
        let Some((a, b)) = sampler.next_pair(pool, &done) else { break };
        let (Some(ma), Some(mb)) = (project.episode_meta(&a), project.episode_meta(&b)) else {
            return Err(Error::Invalid(format!("pair ({a}, {b}) names an episode the project lacks")));
        };
        let started_unix_ms = now_unix_ms();
        let labels = oracle.label(ma, mb);
        let content = project.content_of(&a, &b);
        let record = PairRecord {
            id: String::new(),
            annotator: annotator.clone(),
            a,
            b,
            started_unix_ms,
            ended_unix_ms: now_unix_ms(),
            labels,
            submission: String::new(),
            content,
        };
        let stored = store.append_pair(record)?;
        on_pair(&stored);
        done.insert(sampler_key(&stored.a, &stored.b));
        added += 1;
    }
    Ok(added)
}
