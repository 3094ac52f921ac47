//! `fpl axes`: the project's axis vocabulary, the suggested groups, and the policy axes.

use std::path::Path;

use fpl_core::axes::{DEFAULT_THRESHOLD, EmbeddingCache, PolicyAxes, TextEncoder, suggest_groups, vocabulary};
use fpl_core::data::{PreferenceStore, Project};

/// Prints the vocabulary and suggestions; with `confirm`, saves the suggestions as policy axes.
pub fn run(project_dir: &Path, confirm: bool, threshold: Option<f32>) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let store = PreferenceStore::open(&project.prefs_path())?;
    let vocab = vocabulary(store.active_pairs());
    if vocab.is_empty() {
        anyhow::bail!("{} has no labelled pairs yet (fpl annotate, or the workbench)", store.path().display());
    }
    let mut cache = EmbeddingCache::load(project.root())?;
    let texts: Vec<&str> = vocab.iter().map(|(t, _)| t.as_str()).collect();
    cache.ensure(&texts, &TextEncoder::load_default()?)?;
    cache.save()?;
    let groups = suggest_groups(&vocab, cache.map(), threshold.unwrap_or(DEFAULT_THRESHOLD));

    let mut out = format!("vocabulary ({} phrasings):\n", vocab.len());
    for (t, n) in &vocab {
        out += &format!("  {n:>6}  {t}\n");
    }
    out += &format!("suggested groups ({}):\n", groups.len());
    for g in &groups {
        out += &format!("  {:<24} <- {}\n", g.name, g.phrasings.join(" | "));
    }
    if confirm {
        PolicyAxes { axes: groups }.save(project.root())?;
        out += &format!("saved the suggestions as policy axes in {}\n", PolicyAxes::path(project.root()).display());
    }
    match PolicyAxes::load(project.root())? {
        Some(l) => out += &format!("policy axes L: {}\n", l.names().join(", ")),
        None => out += "policy axes L: none confirmed yet (fpl axes --confirm)\n",
    }
    Ok(out)
}
