//! Named steering targets saved in the project (`steer_presets.json`): axis name -> sigma.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The presets file of a project.
pub fn presets_path(root: &Path) -> PathBuf {
    root.join("steer_presets.json")
}

/// Every preset of a project, by name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Presets {
    pub schema_version: u32,
    pub presets: BTreeMap<String, BTreeMap<String, f32>>,
}

impl Presets {
    /// Reads the project's presets (none when the file is absent); the error names the file.
    pub fn load(root: &Path) -> Result<Self, String> {
        let path = presets_path(root);
        if !path.is_file() {
            return Ok(Self { schema_version: 1, presets: BTreeMap::new() });
        }
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text)
            .map_err(|e| format!("{}: not a presets file ({e}); fix or delete it to save presets", path.display()))
    }

    /// Writes the presets crash-safely (a temporary file synced, renamed over the old one, the
    /// folder synced: [`fpl_core::data::write_json`]).
    pub fn save(&self, root: &Path) -> Result<(), String> {
        fpl_core::data::write_json(&presets_path(root), self).map_err(|e| e.to_string())
    }

    /// The values of preset `name` aligned with `axes` (axes it does not name stay 0).
    pub fn values(&self, name: &str, axes: &[String]) -> Option<Vec<f32>> {
        let p = self.presets.get(name)?;
        Some(axes.iter().map(|a| p.get(a).copied().unwrap_or(0.0)).collect())
    }

    /// Stores `values` (aligned with `axes`) as preset `name`.
    pub fn insert(&mut self, name: &str, axes: &[String], values: &[f32]) {
        self.schema_version = 1;
        self.presets.insert(name.to_owned(), axes.iter().cloned().zip(values.iter().copied()).collect());
    }
}
