//! The axis vocabulary of a project: every phrasing seen with its count, the embedding cache,
//! and the confirmed grouping into policy axes (saved in the project).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::group::Group;
use crate::data::{PairRecord, read_json, write_atomic, write_json};
use crate::{Error, Result};

/// The canonical form of a typed axis: trimmed, inner whitespace collapsed, lower case.
pub fn normalize(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

/// Every phrasing in the given pairs with how often it was used.
pub fn vocabulary<'a>(pairs: impl IntoIterator<Item = &'a PairRecord>) -> Vec<(String, usize)> {
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for p in pairs {
        for l in &p.labels {
            *counts.entry(normalize(&l.axis)).or_default() += 1;
        }
    }
    let mut v: Vec<_> = counts.into_iter().collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    v
}

/// The policy axes L: confirmed groups of phrasings. Index = axis index everywhere downstream.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyAxes {
    pub axes: Vec<Group>,
}

impl PolicyAxes {
    /// Where a project keeps them.
    pub fn path(project_root: &Path) -> PathBuf {
        project_root.join("axes").join("policy_axes.json")
    }

    /// Loads the project's policy axes; `None` if none were confirmed yet.
    pub fn load(project_root: &Path) -> Result<Option<Self>> {
        let path = Self::path(project_root);
        if !path.exists() {
            return Ok(None);
        }
        Ok(Some(read_json(&path, "policy axes")?))
    }

    /// Saves them into the project.
    pub fn save(&self, project_root: &Path) -> Result<()> {
        let path = Self::path(project_root);
        let dir = project_root.join("axes");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        write_json(&path, self)
    }

    /// Index of the policy axis a phrasing belongs to.
    pub fn axis_of(&self, text: &str) -> Option<usize> {
        let t = normalize(text);
        self.axes.iter().position(|g| g.phrasings.contains(&t))
    }

    /// The axis names, in order.
    pub fn names(&self) -> Vec<&str> {
        self.axes.iter().map(|g| g.name.as_str()).collect()
    }
}

/// Sentence embeddings of axis texts, cached per text in the project (`axes/embeddings.json`).
#[derive(Debug, Default)]
pub struct EmbeddingCache {
    path: Option<PathBuf>,
    map: HashMap<String, Vec<f32>>,
    dirty: bool,
}

impl EmbeddingCache {
    /// Loads the cache of a project (empty if absent).
    pub fn load(project_root: &Path) -> Result<Self> {
        let path = project_root.join("axes").join("embeddings.json");
        let map: HashMap<String, Vec<f32>> =
            if path.exists() { read_json(&path, "embedding cache")? } else { HashMap::new() };
        if let Some((t, e)) = map.iter().find(|(_, e)| e.len() != super::EMBED_DIM || e.iter().any(|v| !v.is_finite()))
        {
            return Err(crate::Error::bad_file(
                &path,
                format!("the embedding of '{t}' has {} values (expected {} finite ones)", e.len(), super::EMBED_DIM),
            ));
        }
        Ok(Self { path: Some(path), map, dirty: false })
    }

    /// All cached embeddings.
    pub fn map(&self) -> &HashMap<String, Vec<f32>> {
        &self.map
    }

    /// The embedding of a (normalised) text, if cached.
    pub fn get(&self, text: &str) -> Option<&Vec<f32>> {
        self.map.get(&normalize(text))
    }

    /// Embeds every text not yet cached.
    #[cfg(feature = "encoder")]
    pub fn ensure(&mut self, texts: &[&str], encoder: &super::TextEncoder) -> Result<()> {
        let mut missing: Vec<String> =
            texts.iter().map(|t| normalize(t)).filter(|t| !self.map.contains_key(t)).collect();
        missing.sort();
        missing.dedup();
        if missing.is_empty() {
            return Ok(());
        }
        let refs: Vec<&str> = missing.iter().map(String::as_str).collect();
        for (t, e) in missing.iter().zip(encoder.embed(&refs)?) {
            self.map.insert(t.clone(), e);
        }
        self.dirty = true;
        Ok(())
    }

    /// Writes the cache back if it changed.
    pub fn save(&mut self) -> Result<()> {
        let Some(path) = &self.path else { return Ok(()) };
        if !self.dirty {
            return Ok(());
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let text = serde_json::to_vec(&self.map).map_err(|e| Error::encode(path.display(), e))?;
        write_atomic(path, &text)?;
        self.dirty = false;
        Ok(())
    }
}
