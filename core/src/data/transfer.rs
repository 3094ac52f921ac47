//! Moving a project's preferences in and out: export of its active pairs as the FPL reference
//! layout or CSV, and import from such a folder or a JSONL store file, skipping judgements the
//! store already holds and refusing pairs that name episodes the project lacks. The CLI prints
//! the reports, the workbench shows them.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::{
    PairRecord, PreferenceStore, Project, StoreEntry, export_csv, export_fpl_layout, import_fpl_layout, parse_store,
};
use super::{same_judgement, write_atomic};
use crate::{Error, Result};

/// The formats preferences are exported in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrefsFormat {
    /// The FPL reference layout: a folder per pair.
    Fpl,
    /// One row per (pair, axis label).
    Csv,
}

/// What an export wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Exported {
    pub format: PrefsFormat,
    /// Pairs written.
    pub pairs: usize,
    pub to: PathBuf,
}

impl std::fmt::Display for Exported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.format {
            PrefsFormat::Fpl => write!(f, "wrote {} pair folders to {}", self.pairs, self.to.display()),
            PrefsFormat::Csv => write!(f, "wrote {} pairs to {}", self.pairs, self.to.display()),
        }
    }
}

/// What an import added.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Imported {
    pub added: usize,
    /// Pairs whose judgement the store already held.
    pub skipped: usize,
    /// Pairs whose judgement the store holds retracted (the user undid it): they stay out.
    pub retracted: usize,
    pub store: PathBuf,
}

impl std::fmt::Display for Imported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "imported {} pairs into {} ({} already present", self.added, self.store.display(), self.skipped)?;
        if self.retracted > 0 {
            write!(f, ", {} retracted in the project and left out", self.retracted)?;
        }
        write!(f, ")")
    }
}

/// Exports the project's active pairs to `out` in `format`.
pub fn export_prefs(project: &Project, format: PrefsFormat, out: &Path) -> Result<Exported> {
    let store = PreferenceStore::open(&project.prefs_path())?;
    let pairs = store.active_pairs();
    let n = match format {
        PrefsFormat::Fpl => export_fpl_layout(&pairs, out)?,
        PrefsFormat::Csv => {
            write_atomic(out, export_csv(&pairs, &|id| project.task_words(id))?.as_bytes())?;
            pairs.len()
        }
    };
    Ok(Exported { format, pairs: n, to: out.to_path_buf() })
}

/// Merges the pairs of an FPL-layout folder or a JSONL store file at `from` into the project's
/// store. Every pair is checked before any is added: one naming an unknown episode refuses the
/// whole import, and the store stays as it was. A judgement the store holds retracted is not
/// brought back: undoing a label survives re-importing an older export.
pub fn import_prefs(project: &Project, from: &Path) -> Result<Imported> {
    let incoming = if from.is_dir() {
        import_fpl_layout(from)?
    } else {
        let bytes = std::fs::read(from).map_err(|e| Error::io(from, e))?;
        let (entries, problems) = parse_store(&bytes, 1, 0);
        if let Some(p) = problems.first() {
            return Err(Error::bad_file(from, p.to_string()));
        }
        let retracted: HashSet<String> = entries
            .iter()
            .filter_map(
                |(_, e)| if let StoreEntry::Retract { retracts, .. } = e { Some(retracts.clone()) } else { None },
            )
            .collect();
        entries
            .into_iter()
            .filter_map(|(_, e)| if let StoreEntry::Pair(p) = e { Some(p) } else { None })
            .filter(|p| !retracted.contains(&p.id))
            .collect()
    };
    for p in &incoming {
        for ep in [&p.a, &p.b] {
            if project.episode_meta(ep).is_none() {
                return Err(Error::bad_file(
                    from,
                    format!("pair {} names episode '{ep}', which is not in {}", p.id, project.root().display()),
                ));
            }
        }
    }
    let mut store = PreferenceStore::open(&project.prefs_path())?;
    let retracted_ids: HashSet<&str> = store
        .entries()
        .iter()
        .filter_map(|e| if let StoreEntry::Retract { retracts, .. } = e { Some(retracts.as_str()) } else { None })
        .collect();
    let withdrawn: Vec<PairRecord> = store
        .entries()
        .iter()
        .filter_map(|e| match e {
            StoreEntry::Pair(p) if retracted_ids.contains(p.id.as_str()) => Some(p.clone()),
            _ => None,
        })
        .collect();
    let (mut added, mut skipped, mut retracted) = (0, 0, 0);
    for p in incoming {
        if withdrawn.iter().any(|q| same_judgement(q, &p)) {
            retracted += 1;
            continue;
        }
        if store.active_pairs().iter().any(|q| same_judgement(q, &p)) {
            skipped += 1;
            continue;
        }
        store.append_pair(p)?;
        added += 1;
    }
    Ok(Imported { added, skipped, retracted, store: store.path().to_path_buf() })
}
