//! The axis text probe: any phrasing scored by a text-conditioned model on the two episodes on
//! screen, on a worker thread (embedding it with the sentence encoder the first time it is seen).

#[cfg(feature = "native")]
use std::sync::Arc;

#[cfg(feature = "native")]
use fpl_core::data::Project;
#[cfg(feature = "native")]
use fpl_core::reward::Sequences;
#[cfg(feature = "native")]
use poll_promise::Promise;

#[cfg(feature = "native")]
use super::ModelCurves;

/// A probe's result: the text, and the curve g of each episode (same order as asked).
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeCurves {
    pub text: String,
    pub model: String,
    pub curves: Vec<(String, Vec<f32>)>,
}

/// Scores `text` on `episodes` with `model` on a thread; the promise holds the curves or why not.
#[cfg(feature = "native")]
pub fn spawn_probe(
    project: Arc<Project>,
    model: Arc<ModelCurves>,
    text: String,
    episodes: Vec<String>,
    ctx: egui::Context,
) -> Promise<Result<ProbeCurves, String>> {
    Promise::spawn_thread("fpl-probe", move || {
        let out = probe(&project, &model, &text, &episodes);
        ctx.request_repaint();
        out
    })
}

/// Scores `text` on `episodes` (the caller's thread).
#[cfg(feature = "native")]
pub fn probe(project: &Project, model: &ModelCurves, text: &str, episodes: &[String]) -> Result<ProbeCurves, String> {
    let Some(r) = &model.reward else {
        return Err(format!("model {} has precomputed curves only: no probe", model.name()));
    };
    let cond = fpl_core::reward::cond_for(project, r, text).map_err(|e| format!("{e:#}"))?;
    let cache = fpl_core::reward::embeddings(project, &[text]).map_err(|e| format!("cannot embed '{text}': {e:#}"))?;
    let cfg = &r.model.config;
    let ids: Vec<&str> = episodes.iter().map(String::as_str).collect();
    let seqs = Sequences::load_only(project, Some(&ids), cfg.stride, Some((cfg.obs_mean.clone(), cfg.obs_std.clone())))
        .map_err(|e| e.to_string())?;
    let out = r.model.curves(&seqs, &ids, &cond, cache.map()).map_err(|e| e.to_string())?;
    Ok(ProbeCurves {
        text: text.to_owned(),
        model: model.name().to_owned(),
        curves: episodes.iter().cloned().zip(out.into_iter().map(|(g, _)| g)).collect(),
    })
}
