//! Preference import and export: the FPL reference layout (a folder per pair holding
//! `preference.json` = {axis: "A" | "B" | "Equal"}; we add `pair.json` naming the episodes so the
//! layout round-trips) and a flat CSV. The reference's `preference.json` has no place for marks
//! (the steps an annotator said it happened at): they travel in our `pair.json`, which the
//! reference code does not read, so a pair exported there and trained on by it loses them.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::prefs::{AxisLabel, Mark, PairRecord, Side, Verdict};
use super::write_json;
use crate::{Error, Result};

/// What `pair.json` holds next to `preference.json`.
#[derive(Serialize, Deserialize)]
struct PairInfo {
    a: String,
    b: String,
    annotator: String,
    #[serde(default)]
    started_unix_ms: u64,
    #[serde(default)]
    ended_unix_ms: u64,
    /// Seconds to decide, per axis.
    #[serde(default)]
    seconds: BTreeMap<String, f32>,
    /// Marks, per axis that has any.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    marks: BTreeMap<String, Vec<Mark>>,
}

/// Writes one folder per pair under `out`.
pub fn export_fpl_layout(pairs: &[&PairRecord], out: &Path) -> Result<usize> {
    // Every id is checked before anything is written: an export lands whole under `out` or not at all.
    for p in pairs {
        super::check_id(&format!("pair '{}' cannot be exported as a folder", p.id.escape_debug()), &p.id)?;
    }
    for p in pairs {
        let dir = out.join(&p.id);
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let prefs: BTreeMap<&str, &str> = p.labels.iter().map(|l| (l.axis.as_str(), l.verdict.as_str())).collect();
        let info = PairInfo {
            a: p.a.clone(),
            b: p.b.clone(),
            annotator: p.annotator.clone(),
            started_unix_ms: p.started_unix_ms,
            ended_unix_ms: p.ended_unix_ms,
            seconds: p.labels.iter().map(|l| (l.axis.clone(), l.seconds)).collect(),
            marks: p.labels.iter().filter(|l| !l.marks.is_empty()).map(|l| (l.axis.clone(), l.marks.clone())).collect(),
        };
        write_json(&dir.join("preference.json"), &prefs)?;
        write_json(&dir.join("pair.json"), &info)?;
    }
    Ok(pairs.len())
}

/// Reads every pair folder under `dir` (sorted by folder name).
pub fn import_fpl_layout(dir: &Path) -> Result<Vec<PairRecord>> {
    let mut folders: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(std::result::Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("preference.json").is_file())
        .collect();
    folders.sort();
    if folders.is_empty() {
        return Err(Error::bad_file(dir, "no pair folders with a preference.json"));
    }
    let mut out = Vec::new();
    for f in folders {
        let pref_path = f.join("preference.json");
        let info_path = f.join("pair.json");
        let text = std::fs::read_to_string(&pref_path).map_err(|e| Error::io(&pref_path, e))?;
        let prefs: BTreeMap<String, String> = serde_json::from_str(&text)
            .map_err(|e| Error::bad_file(&pref_path, format!("expected {{axis: \"A\"|\"B\"|\"Equal\"}}: {e}")))?;
        let text = std::fs::read_to_string(&info_path).map_err(|e| Error::io(&info_path, e))?;
        let info: PairInfo = serde_json::from_str(&text)
            .map_err(|e| Error::bad_file(&info_path, format!("bad pair description: {e}")))?;
        let mut labels = Vec::new();
        for (axis, v) in prefs {
            let verdict = Verdict::parse(&v).ok_or_else(|| {
                Error::bad_file(&pref_path, format!("axis '{axis}': verdict '{v}' is not A, B or Equal"))
            })?;
            if axis.trim().is_empty() {
                return Err(Error::bad_file(&pref_path, "an axis text is empty"));
            }
            let seconds = info.seconds.get(&axis).copied().unwrap_or(0.0);
            let marks = info.marks.get(&axis).cloned().unwrap_or_default();
            labels.push(AxisLabel { axis, verdict, seconds, marks });
        }
        out.push(PairRecord {
            id: f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            annotator: info.annotator,
            a: info.a,
            b: info.b,
            started_unix_ms: info.started_unix_ms,
            ended_unix_ms: info.ended_unix_ms,
            labels,
            submission: String::new(),
            content: Vec::new(),
        });
    }
    Ok(out)
}

/// A CSV text cell. Text that a spreadsheet would run as a formula (starting with =, +, -, @, a
/// tab or a carriage return: an axis is free text) gets a leading apostrophe, so it shows as text.
pub(crate) fn text_cell(s: &str) -> String {
    if s.starts_with(['=', '+', '-', '@', '\t', '\r']) { format!("'{s}") } else { s.to_owned() }
}

/// A CSV document (written by the `csv` crate, which quotes what needs quoting) of `header` and
/// `rows`; every cell is taken as it is, so callers pass text through [`text_cell`].
pub(crate) fn csv_document(header: &[&str], rows: impl IntoIterator<Item = Vec<String>>) -> Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let bad = |e: csv::Error| Error::encode("csv", e);
    w.write_record(header).map_err(bad)?;
    for r in rows {
        w.write_record(&r).map_err(bad)?;
    }
    let bytes = w.into_inner().map_err(|e| Error::encode("csv", e))?;
    String::from_utf8(bytes).map_err(|e| Error::encode("csv", e))
}

/// A label's marks as one cell: "a:123 b:120-140" (side, step or first-last step), empty for none.
pub fn marks_cell(marks: &[Mark]) -> String {
    let one = |m: &Mark| {
        let side = if m.side == Side::A { "a" } else { "b" };
        match m.end {
            Some(end) => format!("{side}:{}-{end}", m.step),
            None => format!("{side}:{}", m.step),
        }
    };
    marks.iter().map(one).collect::<Vec<_>>().join(" ")
}

/// One CSV row per label: pair, a, b, axis, verdict, annotator, seconds, marks ([`marks_cell`]),
/// and the task words of episodes a and b (`task_of`: a dataset's task text, empty otherwise).
pub fn export_csv(pairs: &[&PairRecord], task_of: &dyn Fn(&str) -> String) -> Result<String> {
    let rows = pairs.iter().flat_map(|p| {
        p.labels.iter().map(|l| {
            vec![
                text_cell(&p.id),
                text_cell(&p.a),
                text_cell(&p.b),
                text_cell(&l.axis),
                l.verdict.as_str().to_owned(),
                text_cell(&p.annotator),
                format!("{:.3}", l.seconds),
                marks_cell(&l.marks),
                text_cell(&task_of(&p.a)),
                text_cell(&task_of(&p.b)),
            ]
        })
    });
    csv_document(&["pair", "a", "b", "axis", "verdict", "annotator", "seconds", "marks", "task_a", "task_b"], rows)
}

/// True if `a` and `b` record the same judgement (ids and label order aside): used to skip
/// duplicates on import.
pub fn same_judgement(a: &PairRecord, b: &PairRecord) -> bool {
    fn key(p: &PairRecord) -> Vec<(&str, &str)> {
        let mut l: Vec<(&str, &str)> = p.labels.iter().map(|l| (l.axis.as_str(), l.verdict.as_str())).collect();
        l.sort_unstable();
        l
    }
    a.annotator == b.annotator && a.a == b.a && a.b == b.b && a.started_unix_ms == b.started_unix_ms && key(a) == key(b)
}

#[cfg(test)]
mod tests {
    use super::export_csv;
    use crate::data::{AxisLabel, PairRecord, Verdict};

    #[test]
    fn csv_cells_that_a_spreadsheet_would_run_are_text() {
        let axis = |axis: &str| AxisLabel { axis: axis.into(), verdict: Verdict::A, seconds: 1.0, marks: Vec::new() };
        let p = PairRecord {
            id: "p-000001".into(),
            annotator: "@bob".into(),
            a: "e1".into(),
            b: "e2".into(),
            started_unix_ms: 0,
            ended_unix_ms: 0,
            labels: vec![axis("=HYPERLINK(\"http://x\",\"y\")"), axis("+1"), axis("-speed"), axis("speed, \"fast\"")],
            submission: String::new(),
            content: Vec::new(),
        };
        let csv = export_csv(&[&p], &|_| String::new()).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows[0], "p-000001,e1,e2,\"'=HYPERLINK(\"\"http://x\"\",\"\"y\"\")\",A,'@bob,1.000,,,");
        assert_eq!(rows[1], "p-000001,e1,e2,'+1,A,'@bob,1.000,,,");
        assert_eq!(rows[2], "p-000001,e1,e2,'-speed,A,'@bob,1.000,,,");
        assert_eq!(rows[3], "p-000001,e1,e2,\"speed, \"\"fast\"\"\",A,'@bob,1.000,,,");
    }
}
