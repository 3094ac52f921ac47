//! `fpl reward paraphrases`: a text-mode model's held-out accuracy per axis with the phrasings
//! the labels were typed in, beside its accuracy when the axis is typed as one of the oracle's
//! descriptions of it (sentences it never trained on).

use std::path::Path;

use anyhow::Context as _;
use fpl_core::axes::PolicyAxes;
use fpl_core::data::Project;
use fpl_core::reward::{self, PhrasingAccuracy};

fn pct(v: Option<f32>) -> String {
    v.map_or_else(|| "–".into(), |v| format!("{:.1}", 100.0 * v))
}

/// Runs the measure; `extra` adds paraphrases of the user's own, as "AXIS=SENTENCE".
pub fn paraphrases(project_dir: &Path, model: Option<&str>, extra: &[String], json: bool) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let axes = PolicyAxes::load(project.root())?.context("the project has no policy axes (fpl axes confirm)")?;
    let mut lists = fpl_core::oracle::descriptions(project.task(), &axes);
    for e in extra {
        let (axis, sentence) = e.split_once('=').with_context(|| format!("--add '{e}': expected AXIS=SENTENCE"))?;
        let i = axes.axis_of(axis).with_context(|| format!("--add '{e}': '{axis}' is no policy axis"))?;
        lists[i].push(sentence.trim().to_owned());
    }
    let texts: Vec<&str> = lists.iter().flatten().map(String::as_str).collect();
    let cache = reward::embeddings(&project, &texts)?;
    let loaded = reward::load(&project, model)?;
    let rows = reward::phrasing_accuracy(&project, &loaded, &lists, cache.map())?;
    if json {
        return Ok(serde_json::to_string_pretty(&json_of(&loaded.name, &rows))? + "\n");
    }
    let mut out = format!(
        "model {}: held-out accuracy (%) with the labels' phrasings and with descriptions never trained on\n\n",
        loaded.name
    );
    out += "| axis | held-out comparisons | trained phrasings | descriptions, mean | worst | gap |\n|---|---|---|---|---|---|\n";
    for r in &rows {
        let gap = r.trained.zip(r.mean()).map_or("–".into(), |(t, m)| format!("{:+.1}", 100.0 * (m - t)));
        out += &format!(
            "| {} | {} | {} | {} | {} | {gap} |\n",
            r.axis,
            r.n,
            pct(r.trained),
            pct(r.mean()),
            pct(r.worst())
        );
    }
    out += "\nPer description:\n";
    for r in &rows {
        for (p, a) in &r.paraphrases {
            out += &format!("  {:<14} {:>5}  {p}\n", r.axis, pct(*a));
        }
    }
    Ok(out)
}

fn json_of(model: &str, rows: &[PhrasingAccuracy]) -> serde_json::Value {
    let axes: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "axis": r.axis,
                "held_out": r.n,
                "trained": r.trained,
                "mean": r.mean(),
                "worst": r.worst(),
                "descriptions": r.paraphrases.iter().map(|(p, a)| serde_json::json!({"text": p, "accuracy": a})).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({ "model": model, "axes": axes })
}
