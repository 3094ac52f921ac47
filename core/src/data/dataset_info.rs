//! What an imported project's `dataset.json` says: the dataset's format and source, the
//! observation vector's keys, the rate and the cameras (written by `fpl import`, read by every
//! view; wasm-safe).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::read_json;
use crate::Result;

/// The file in an imported project that says what was imported.
pub const DATASET_FILE: &str = "dataset.json";

/// The dataset formats `fpl import` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatasetFormat {
    Robomimic,
    Lerobot,
}

impl DatasetFormat {
    /// The name on the command line and in `dataset.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Robomimic => "robomimic",
            Self::Lerobot => "lerobot",
        }
    }
}

/// One slice of the observation vector: a dataset key and its width.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObsKey {
    pub name: String,
    pub dim: usize,
}

/// What an imported project's `dataset.json` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    pub format: DatasetFormat,
    /// The file or folder imported, as given (made absolute).
    pub source: String,
    /// The observation vector, key by key, in order.
    pub obs_keys: Vec<ObsKey>,
    /// The dataset's name for the actions (`actions`, `action`).
    pub action_key: String,
    pub action_dim: usize,
    pub fps: f32,
    /// The cameras whose frames the episodes reference.
    pub cameras: Vec<String>,
    /// Whether each episode's final observation repeats its last row (LeRobot: no state after
    /// the last action).
    pub last_obs_repeated: bool,
    /// robomimic's `data` attribute `env_args`, parsed (the environment the demos were recorded in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_args: Option<serde_json::Value>,
    /// LeRobot's `codebase_version` (v2.1, v3.0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub codebase_version: Option<String>,
    /// The robot, in the dataset's words (LeRobot's `robot_type`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_type: Option<String>,
}

impl DatasetInfo {
    /// One name per observation value: the key, with the index inside it where it is wider
    /// than one (`robot0_eef_pos[2]`).
    pub fn channel_names(&self) -> Vec<String> {
        self.obs_keys
            .iter()
            .flat_map(|k| (0..k.dim).map(move |i| if k.dim == 1 { k.name.clone() } else { format!("{}[{i}]", k.name) }))
            .collect()
    }

    /// Reads `project/dataset.json`; None where the project was not imported.
    pub fn read(project: &Path) -> Result<Option<Self>> {
        let file = project.join(DATASET_FILE);
        if file.is_file() { read_json(&file, "dataset description").map(Some) } else { Ok(None) }
    }
}
