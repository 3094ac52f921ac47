//! `fpl prefs export|import`: preferences to and from the FPL reference layout, CSV and JSONL.

use std::path::Path;

use anyhow::{Context as _, bail};
use fpl_core::data::{
    PreferenceStore, Project, StoreEntry, export_csv, export_fpl_layout, import_fpl_layout, parse_store, same_judgement,
};

/// Exports the project's active pairs as `fpl` (folder per pair) or `csv`.
pub fn export(project_dir: &Path, format: &str, out: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let store = PreferenceStore::open(&project.prefs_path())?;
    let pairs = store.active_pairs();
    match format {
        "fpl" => {
            let n = export_fpl_layout(&pairs, out)?;
            Ok(format!("wrote {n} pair folders to {}\n", out.display()))
        }
        "csv" => {
            std::fs::write(out, export_csv(&pairs)).with_context(|| format!("cannot write {}", out.display()))?;
            Ok(format!("wrote {} pairs to {}\n", pairs.len(), out.display()))
        }
        other => bail!("unknown format '{other}' (known: fpl, csv)"),
    }
}

/// Merges pairs from an FPL-layout folder or a JSONL store file into the project's store,
/// skipping judgements it already holds and refusing pairs that name unknown episodes.
pub fn import(project_dir: &Path, from: &Path) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let incoming = if from.is_dir() {
        import_fpl_layout(from)?
    } else {
        let bytes = std::fs::read(from).with_context(|| format!("cannot read {}", from.display()))?;
        let (entries, problems) = parse_store(&bytes, 1, 0);
        if let Some(p) = problems.first() {
            bail!("{}: {p}", from.display());
        }
        let retracted: std::collections::HashSet<String> = entries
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
                bail!(
                    "{}: pair {} names episode '{ep}', which is not in {}",
                    from.display(),
                    p.id,
                    project_dir.display()
                );
            }
        }
    }
    let mut store = PreferenceStore::open(&project.prefs_path())?;
    let (mut added, mut skipped) = (0, 0);
    for p in incoming {
        if store.active_pairs().iter().any(|q| same_judgement(q, &p)) {
            skipped += 1;
            continue;
        }
        store.append_pair(p)?;
        added += 1;
    }
    Ok(format!("imported {added} pairs into {} ({skipped} already present)\n", store.path().display()))
}
