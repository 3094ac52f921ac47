//! `fpl annotate --oracle`: label pairs with a simulated annotator into the project's store.

use std::collections::HashSet;
use std::path::Path;

use anyhow::{Context as _, bail};
use fpl_core::data::{PairRecord, PreferenceStore, Project, now_unix_ms};
use fpl_core::oracle::{Oracle, OracleConfig, PairSampler, UniformSampler};

/// Options of `fpl annotate`.
pub struct AnnotateArgs<'a> {
    pub project: &'a Path,
    pub pairs: usize,
    pub single: bool,
    pub mistake_rate: f64,
    pub seed: u64,
}

/// Appends `pairs` oracle-labelled pairs; returns the report to print.
pub fn run(args: &AnnotateArgs<'_>) -> anyhow::Result<String> {
    if !(0.0..=0.5).contains(&args.mistake_rate) {
        bail!("--mistake-rate must be in [0, 0.5], got {}", args.mistake_rate);
    }
    let project = Project::open(args.project)?;
    let episodes = project.episodes();
    if episodes.len() < 2 {
        bail!("{} holds {} episodes; generate demos first (fpl demos)", args.project.display(), episodes.len());
    }
    let mut store = PreferenceStore::open(&project.prefs_path())?;
    let mut report = String::new();
    for p in store.problems() {
        report += &format!("warning: {}: {p}\n", store.path().display());
    }
    let mut oracle = Oracle::new(
        project.task(),
        OracleConfig { single: args.single, mistake_rate: args.mistake_rate, seed: args.seed },
    );
    let annotator = oracle.annotator_id();
    let mut done: HashSet<(String, String)> = store
        .active_pairs()
        .iter()
        .filter(|p| p.annotator == annotator)
        .map(|p| fpl_core::oracle::sampler_key(&p.a, &p.b))
        .collect();
    let pool: Vec<String> = episodes.iter().map(|m| m.id.clone()).collect();
    let mut sampler = UniformSampler::new(args.seed ^ done.len() as u64);
    let bar = super::progress_bar(args.pairs as u64, "annotate");
    let mut labels = 0;
    let mut added = 0;
    for _ in 0..args.pairs {
        let Some((a, b)) = sampler.next_pair(&pool, &done) else {
            report += "note: every pair of this project is already labelled by this annotator\n";
            break;
        };
        let (ma, mb) = (
            project.episode_meta(&a).context("episode vanished")?,
            project.episode_meta(&b).context("episode vanished")?,
        );
        let started = now_unix_ms();
        let pair_labels = oracle.label(ma, mb);
        labels += pair_labels.len();
        let record = PairRecord {
            id: String::new(),
            annotator: annotator.clone(),
            a,
            b,
            started_unix_ms: started,
            ended_unix_ms: now_unix_ms(),
            labels: pair_labels,
        };
        let stored = store.append_pair(record)?;
        done.insert(fpl_core::oracle::sampler_key(&stored.a, &stored.b));
        added += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    report += &format!(
        "appended {added} pairs ({labels} labels) by {annotator} to {}; the store holds {} active pairs\n",
        store.path().display(),
        store.active_pairs().len()
    );
    Ok(report)
}
