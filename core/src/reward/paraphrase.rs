//! Held-out accuracy of a text-mode reward model when each axis is typed as a description of
//! what it is about instead of one of the phrasings it was trained on: whether the conditioning
//! carries the axis's meaning or only its words.

use super::data::{CondKey, Sequences, TextTable, build_labels};
use super::folder::LoadedReward;
use super::net::Conditioning;
use super::train::accuracy;
use crate::axes::{PolicyAxes, normalize};
use crate::data::{PreferenceStore, Project};
use crate::{Error, Result};

/// One policy axis: accuracy on its held-out comparisons as labelled, and with every comparison's
/// text replaced by each paraphrase in turn.
#[derive(Clone, Debug, PartialEq)]
pub struct PhrasingAccuracy {
    pub axis: String,
    /// Held-out comparisons along the axis.
    pub n: usize,
    /// With the phrasings the labels were typed in (those trained on).
    pub trained: Option<f32>,
    pub paraphrases: Vec<(String, Option<f32>)>,
}

impl PhrasingAccuracy {
    /// Mean over the paraphrases.
    pub fn mean(&self) -> Option<f32> {
        let v: Vec<f32> = self.paraphrases.iter().filter_map(|(_, a)| *a).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f32>() / v.len() as f32)
    }

    /// The lowest paraphrase accuracy.
    pub fn worst(&self) -> Option<f32> {
        self.paraphrases.iter().filter_map(|(_, a)| *a).reduce(f32::min)
    }
}

/// Scores the held-out comparisons of `loaded` (the split its training seed drew) along each
/// policy axis with the labels' own phrasings and with each of `paraphrases[axis]`; `text` must
/// hold the embeddings of every label phrasing and every paraphrase.
pub fn phrasing_accuracy(
    project: &Project,
    loaded: &LoadedReward,
    paraphrases: &[Vec<String>],
    text: &TextTable,
) -> Result<Vec<PhrasingAccuracy>> {
    let config = &loaded.model.config;
    if config.net.conditioning != Conditioning::Text {
        return Err(Error::model(
            format!("reward model '{}'", loaded.name),
            "it is conditioned on heads: only a text-mode model reads paraphrases",
        ));
    }
    if loaded.stats.refit {
        return Err(Error::model(
            format!("reward model '{}'", loaded.name),
            "it was refitted on every pair, so no comparison is held out from it; measure a model trained \
                      without --refit",
        ));
    }
    let axes = PolicyAxes::load(project.root())?
        .ok_or_else(|| Error::NoPolicyAxes { project: project.root().to_path_buf() })?;
    let k = config.axes.len();
    if paraphrases.len() != k {
        return Err(Error::Invalid(format!("{} paraphrase lists for {k} policy axes", paraphrases.len())));
    }
    let store = PreferenceStore::open(&project.prefs_path())?;
    // The pairs training read (stale ones left out), so the split is the one it drew.
    let (pairs, _) = project.training_pairs(&store);
    let labels = build_labels(&pairs, &axes, false, false, loaded.stats.seed)?;
    let seqs = Sequences::load(project, config.stride, Some((config.obs_mean.clone(), config.obs_std.clone())))?;
    let mut out = Vec::with_capacity(k);
    for (a, name) in config.axes.iter().enumerate() {
        let own: Vec<_> = labels.val.iter().filter(|c| c.axis == Some(a)).cloned().collect();
        let trained = accuracy(&loaded.model, &seqs, &own, k, text)?[a];
        let mut scored = Vec::with_capacity(paraphrases[a].len());
        for p in &paraphrases[a] {
            let typed = normalize(p);
            let as_p: Vec<_> = own
                .iter()
                .cloned()
                .map(|mut c| {
                    c.cond = CondKey::Text(typed.clone());
                    c
                })
                .collect();
            scored.push((p.clone(), accuracy(&loaded.model, &seqs, &as_p, k, text)?[a]));
        }
        out.push(PhrasingAccuracy { axis: name.clone(), n: own.len(), trained, paraphrases: scored });
    }
    Ok(out)
}
