//! `fpl annotate --oracle`: label pairs with a simulated annotator into the project's store.

use std::path::Path;

use anyhow::bail;
use fpl_core::axes::vocabulary;
use fpl_core::data::{PreferenceStore, Project};
use fpl_core::oracle::{Oracle, OracleConfig, PairSampler, UncertaintySampler, UniformSampler, annotate_with};

/// Options of `fpl annotate`.
pub struct AnnotateArgs<'a> {
    pub project: &'a Path,
    pub pairs: usize,
    pub single: bool,
    pub mistake_rate: f64,
    pub seed: u64,
    /// Pairs the current reward model is least sure about first (as the workbench's queue).
    pub uncertain: bool,
    /// Share of the labels on axes with an event that carry the event's step as a mark.
    pub marks: f64,
    /// Descriptive wordings too, and the policy axes confirmed as the annotator groups them.
    pub descriptive: bool,
}

/// Appends `pairs` oracle-labelled pairs; returns the report to print.
pub fn run(args: &AnnotateArgs<'_>) -> anyhow::Result<String> {
    if !(0.0..=0.5).contains(&args.mistake_rate) {
        bail!("--mistake-rate must be in [0, 0.5], got {}", args.mistake_rate);
    }
    if !(0.0..=1.0).contains(&args.marks) {
        bail!("--marks must be a share in [0, 1], got {}", args.marks);
    }
    let project = Project::open(args.project)?;
    if fpl_core::oracle::task_axes(project.task()).is_empty() {
        bail!(
            "{}: the simulated annotator knows only the simulated tasks' axes; label an imported \
             dataset in the workbench (Annotate) or bring labels with `fpl prefs import`",
            args.project.display()
        );
    }
    let episodes = project.episodes();
    if episodes.len() < 2 {
        bail!("{} holds {} episodes; generate demos first (fpl demos)", args.project.display(), episodes.len());
    }
    let store = PreferenceStore::open(&project.prefs_path())?;
    let mut report = String::new();
    for p in store.problems() {
        report += &format!("warning: {}: {p}\n", store.path().display());
    }
    let mut oracle = Oracle::new(
        project.task(),
        OracleConfig {
            single: args.single,
            mistake_rate: args.mistake_rate,
            seed: args.seed,
            marks: args.marks,
            descriptive: args.descriptive,
        },
    );
    let annotator = oracle.annotator_id();
    let already = store.active_pairs().iter().filter(|p| p.annotator == annotator).count();
    let pool: Vec<String> = episodes.iter().map(|m| m.id.clone()).collect();
    let bar = super::progress_bar(args.pairs as u64, "annotate");
    let (mut labels, mut marked) = (0, 0);
    let seed = args.seed ^ already as u64;
    let scores = if args.uncertain {
        let s = crate::workspace::load_scores(args.project).map_err(anyhow::Error::msg)?;
        Some(s.ok_or_else(|| anyhow::anyhow!("--uncertain needs a trained reward model (fpl reward train)"))?)
    } else {
        None
    };
    let mut uniform = UniformSampler::new(seed);
    let mut uncertain = scores.as_ref().map(|sc| {
        UncertaintySampler::new(seed, 64, |a: &str, b: &str| crate::annotate::session::uncertainty(sc, a, b))
    });
    let sampler: &mut dyn PairSampler = match &mut uncertain {
        Some(u) => u,
        None => &mut uniform,
    };
    let added = annotate_with(&project, &pool, &mut oracle, args.pairs, sampler, &mut |p| {
        labels += p.labels.len();
        marked += p.labels.iter().filter(|l| !l.marks.is_empty()).count();
        bar.inc(1);
    })?;
    if added < args.pairs {
        report += "note: every pair of this project is already labelled by this annotator\n";
    }
    bar.finish_and_clear();
    report += &format!(
        "appended {added} pairs ({labels} labels{}) by {annotator} to {}; the store holds {} active pairs\n",
        if marked > 0 { format!(", {marked} with marks") } else { String::new() },
        store.path().display(),
        store.active_pairs().len() + added
    );
    if args.descriptive {
        let store = PreferenceStore::open(&project.prefs_path())?;
        let axes = fpl_core::oracle::confirmed_axes(project.task(), &vocabulary(store.active_pairs()));
        axes.save(project.root())?;
        report += &format!("confirmed {} policy axes as the annotator groups its wordings\n", axes.axes.len());
    }
    Ok(report)
}
