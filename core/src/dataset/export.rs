//! Labels back out to a LeRobot pipeline: one parquet table, a row per (pair, axis label), keyed
//! by the dataset's own episode indices (`episode_index_a`, `episode_index_b`), so it joins onto
//! the dataset's episodes table. With a reward model, each of its axes adds two columns,
//! `score_a/<axis>` and `score_b/<axis>`: the episodes' standardised scores.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, Float32Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;

use crate::data::{PreferenceStore, Project, Verdict, write_atomic};
use crate::reward::LoadedReward;
use crate::{Error, Result};

/// What the export wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LerobotExport {
    pub rows: usize,
    pub pairs: usize,
    /// The reward model whose scores are columns, if any.
    pub model: Option<String>,
}

impl std::fmt::Display for LerobotExport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} labels of {} pairs", self.rows, self.pairs)?;
        match &self.model {
            Some(m) => write!(f, ", with the standardised scores of reward model {m}"),
            None => f.write_str(" (no reward model trained: no score columns)"),
        }
    }
}

fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::A => "A",
        Verdict::B => "B",
        Verdict::Equal => "Equal",
    }
}

/// Writes the project's active pairs to the parquet file `out` (atomically). Every episode must
/// have come from a dataset (its index is the join key); `reward` adds the score columns.
pub fn export_lerobot(project: &Project, reward: Option<&LoadedReward>, out: &Path) -> Result<LerobotExport> {
    let store = PreferenceStore::open(&project.prefs_path())?;
    let pairs = store.active_pairs();
    let index_of = |id: &str| -> Result<i64> {
        let meta = project.episode_meta(id).ok_or_else(|| {
            Error::Invalid(format!(
                "{}: a label names episode '{id}', which it does not hold",
                project.root().display()
            ))
        })?;
        let origin = meta.origin.as_ref().ok_or_else(|| {
            Error::episode(
                id.to_owned(),
                "it was not imported from a dataset, so it has no episode index to join on (use --format csv)",
            )
        })?;
        i64::try_from(origin.episode_index).map_err(|_| Error::episode(id.to_owned(), "index too large"))
    };
    let axes: Vec<String> = reward.map(|r| r.model.config.axes.clone()).unwrap_or_default();
    let (mut pair_id, mut ia, mut ib, mut axis, mut verdict, mut annotator) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut seconds, mut started, mut marks) = (Vec::new(), Vec::new(), Vec::new());
    let (mut task_a, mut task_b) = (Vec::new(), Vec::new());
    let mut scores: Vec<Vec<Option<f32>>> = vec![Vec::new(); 2 * axes.len()];
    for p in &pairs {
        let (a, b) = (index_of(&p.a)?, index_of(&p.b)?);
        let sa = reward.and_then(|r| r.standardized(&p.a));
        let sb = reward.and_then(|r| r.standardized(&p.b));
        for l in &p.labels {
            pair_id.push(p.id.clone());
            ia.push(a);
            ib.push(b);
            axis.push(l.axis.clone());
            verdict.push(verdict_name(l.verdict));
            annotator.push(p.annotator.clone());
            seconds.push(l.seconds);
            marks.push(crate::data::marks_cell(&l.marks));
            task_a.push(project.task_words(&p.a));
            task_b.push(project.task_words(&p.b));
            started.push(i64::try_from(p.started_unix_ms).unwrap_or(i64::MAX));
            for k in 0..axes.len() {
                scores[2 * k].push(sa.as_ref().map(|s| s[k]));
                scores[2 * k + 1].push(sb.as_ref().map(|s| s[k]));
            }
        }
    }
    let mut fields = vec![
        Field::new("pair_id", DataType::Utf8, false),
        Field::new("episode_index_a", DataType::Int64, false),
        Field::new("episode_index_b", DataType::Int64, false),
        Field::new("axis", DataType::Utf8, false),
        Field::new("verdict", DataType::Utf8, false),
        Field::new("annotator", DataType::Utf8, false),
        Field::new("seconds", DataType::Float32, false),
        Field::new("started_unix_ms", DataType::Int64, false),
        Field::new("marks", DataType::Utf8, false),
        Field::new("task_a", DataType::Utf8, false),
        Field::new("task_b", DataType::Utf8, false),
    ];
    let rows = pair_id.len();
    let mut arrays: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(pair_id)),
        Arc::new(Int64Array::from(ia)),
        Arc::new(Int64Array::from(ib)),
        Arc::new(StringArray::from(axis)),
        Arc::new(StringArray::from(verdict)),
        Arc::new(StringArray::from(annotator)),
        Arc::new(Float32Array::from(seconds)),
        Arc::new(Int64Array::from(started)),
        Arc::new(StringArray::from(marks)),
        Arc::new(StringArray::from(task_a)),
        Arc::new(StringArray::from(task_b)),
    ];
    for (k, name) in axes.iter().enumerate() {
        for (side, col) in [("a", 2 * k), ("b", 2 * k + 1)] {
            fields.push(Field::new(format!("score_{side}/{name}"), DataType::Float32, true));
            arrays.push(Arc::new(Float32Array::from(std::mem::take(&mut scores[col]))));
        }
    }
    let batch =
        RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).map_err(|e| Error::encode(out.display(), e))?;
    let mut bytes = Vec::new();
    let mut writer =
        ArrowWriter::try_new(&mut bytes, batch.schema(), None).map_err(|e| Error::encode(out.display(), e))?;
    writer.write(&batch).map_err(|e| Error::encode(out.display(), e))?;
    writer.close().map_err(|e| Error::encode(out.display(), e))?;
    write_atomic(out, &bytes)?;
    Ok(LerobotExport { rows, pairs: pairs.len(), model: reward.map(|r| r.name.clone()) })
}
