//! The project folder: `fpl.toml`, `scene.json`, and `episodes/` with one safetensors file per
//! episode plus `index.json` (the metadata of all of them, rewritten atomically).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{
    Episode, EpisodeMeta, SceneDesc, TaskKind, decode_episode, encode_episode, read_json, write_atomic, write_json,
};
use crate::{Error, Result};

/// File name of the project settings.
pub const PROJECT_FILE: &str = "fpl.toml";
/// Schema version written into `fpl.toml`; newer files are refused.
pub const SCHEMA_VERSION: u32 = 1;

/// The settings in `fpl.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectConfig {
    pub schema_version: u32,
    /// The task whose episodes the project holds (never the inverted variant: it shares the data).
    pub task: TaskKind,
    pub created_by: String,
    /// The data seed the project's demos were generated from (`fpl demos --seed`, an experiment's
    /// seed); its [`super::Split`] decides whether commands that choose settings may use it.
    /// Absent for imported data and projects made before the field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demo_seed: Option<u64>,
}

impl ProjectConfig {
    /// Reads and checks `root/fpl.toml` alone (no episode index): what [`Project::open`] starts
    /// with, for callers that only need the task.
    pub fn read(root: &Path) -> Result<Self> {
        let file = root.join(PROJECT_FILE);
        if !file.is_file() {
            return Err(Error::bad_file(root, format!("not an FPL project (no {PROJECT_FILE})")));
        }
        let text = std::fs::read_to_string(&file).map_err(|e| Error::io(&file, e))?;
        let config: Self = toml::from_str(&text).map_err(|e| Error::bad_file(&file, e.to_string()))?;
        if config.schema_version > SCHEMA_VERSION {
            return Err(Error::bad_file(
                &file,
                format!(
                    "schema version {} is newer than this fpl understands ({SCHEMA_VERSION})",
                    config.schema_version
                ),
            ));
        }
        Ok(config)
    }
}

/// An open project folder.
#[derive(Debug)]
pub struct Project {
    root: PathBuf,
    config: ProjectConfig,
    episodes: Vec<EpisodeMeta>,
}

impl Project {
    /// Creates a new project for `task` in `root` (the folder may exist but must not hold a project).
    pub fn create(root: &Path, task: TaskKind) -> Result<Self> {
        let file = root.join(PROJECT_FILE);
        if file.exists() {
            return Err(Error::bad_file(&file, "a project already exists here"));
        }
        std::fs::create_dir_all(root.join("episodes")).map_err(|e| Error::io(root.join("episodes"), e))?;
        let config = ProjectConfig {
            schema_version: SCHEMA_VERSION,
            task: task.data_task(),
            created_by: format!("fpl {}", crate::VERSION),
            demo_seed: None,
        };
        let text = toml::to_string(&config).map_err(|e| Error::encode(file.display(), e))?;
        write_atomic(&file, text.as_bytes())?;
        Ok(Self { root: root.to_path_buf(), config, episodes: Vec::new() })
    }

    /// A project held in memory (a web bundle): its settings and episode index, no folder behind
    /// it (`load_episode` and the writers fail). The schema version is checked as `open` does.
    pub fn from_parts(root: PathBuf, config: ProjectConfig, episodes: Vec<EpisodeMeta>) -> Result<Self> {
        if config.schema_version > SCHEMA_VERSION {
            return Err(Error::Invalid(format!(
                "project schema version {} is newer than this fpl understands ({SCHEMA_VERSION})",
                config.schema_version
            )));
        }
        Ok(Self { root, config, episodes })
    }

    /// Opens the project in `root`; the error names the file and what is wrong with it.
    pub fn open(root: &Path) -> Result<Self> {
        let config = ProjectConfig::read(root)?;
        let index = root.join("episodes").join("index.json");
        let episodes: Vec<EpisodeMeta> = if index.is_file() { read_json(&index, "episode index")? } else { Vec::new() };
        let mut seen = std::collections::HashSet::new();
        for (i, m) in episodes.iter().enumerate() {
            if let Some(p) = super::id_problem(&m.id) {
                return Err(Error::bad_file(&index, format!("episode {i}: {p}")));
            }
            if !seen.insert(m.id.as_str()) {
                return Err(Error::bad_file(&index, format!("episode {i}: id '{}' appears twice", m.id)));
            }
            if let Err(p) = m.check_dims() {
                return Err(Error::bad_file(&index, format!("episode '{}': {p}", m.id)));
            }
        }
        Ok(Self { root: root.to_path_buf(), config, episodes })
    }

    /// Opens the project in `root`, or creates one for `task` if there is none. A project of
    /// another task is an error.
    pub fn open_or_create(root: &Path, task: TaskKind) -> Result<Self> {
        if root.join(PROJECT_FILE).is_file() {
            let p = Self::open(root)?;
            if p.config.task != task.data_task() {
                return Err(Error::bad_file(
                    root.join(PROJECT_FILE),
                    format!("this project holds {} episodes, not {}", p.config.task, task.data_task()),
                ));
            }
            Ok(p)
        } else {
            Self::create(root, task)
        }
    }

    /// The project folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The settings from `fpl.toml`.
    pub fn config(&self) -> &ProjectConfig {
        &self.config
    }

    /// Records the data seed the project's demos come from in `fpl.toml`.
    pub fn set_demo_seed(&mut self, seed: Option<u64>) -> Result<()> {
        self.config.demo_seed = seed;
        let file = self.root.join(PROJECT_FILE);
        let text = toml::to_string(&self.config).map_err(|e| Error::encode(file.display(), e))?;
        write_atomic(&file, text.as_bytes())
    }

    /// An error when the project's demos come from a test seed: `what` chooses settings and must
    /// not see them ([`super::Split::refuse_test`]).
    pub fn refuse_test_split(&self, what: &str) -> Result<()> {
        match self.config.demo_seed {
            Some(seed) => super::Split::refuse_test(seed, what)
                .map_err(|e| Error::bad_file(self.root.join(PROJECT_FILE), e.to_string())),
            None => Ok(()),
        }
    }

    /// The project's task.
    pub fn task(&self) -> TaskKind {
        self.config.task
    }

    /// Metadata of every episode, in index order.
    pub fn episodes(&self) -> &[EpisodeMeta] {
        &self.episodes
    }

    /// Metadata of one episode.
    pub fn episode_meta(&self, id: &str) -> Option<&EpisodeMeta> {
        self.episodes.iter().find(|m| m.id == id)
    }

    /// The task words of episode `id` (an imported dataset's task text; empty for a simulated
    /// or unknown episode): what the label exports carry beside each episode.
    pub fn task_words(&self, id: &str) -> String {
        self.episode_meta(id).and_then(|m| m.origin.as_ref()).and_then(super::Origin::task_words).unwrap_or_default()
    }

    fn episode_path(&self, id: &str) -> PathBuf {
        self.root.join("episodes").join(format!("{id}.safetensors"))
    }

    /// Loads one episode's arrays from disk.
    pub fn load_episode(&self, id: &str) -> Result<Episode> {
        let Some(indexed) = self.episode_meta(id) else {
            return Err(Error::Invalid(format!("{}: no episode '{id}' in this project", self.root.display())));
        };
        let path = self.episode_path(id);
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let ep = decode_episode(&bytes, &path)?;
        if !ep.meta.same_shape(indexed) {
            let index = self.root.join("episodes").join("index.json");
            return Err(Error::bad_file(
                &path,
                format!(
                    "the file holds episode {}, the index {} says {}",
                    ep.meta.shape(),
                    index.display(),
                    indexed.shape()
                ),
            ));
        }
        Ok(ep)
    }

    /// Writes the episodes' files, then adds them to the index (atomically). Ids must be new.
    pub fn add_episodes(&mut self, episodes: &[Episode]) -> Result<()> {
        for ep in episodes {
            super::check_id("episode", &ep.meta.id)?;
            ep.meta.check_dims().map_err(|p| Error::Invalid(format!("episode '{}': {p}", ep.meta.id)))?;
            if self.episode_meta(&ep.meta.id).is_some() {
                return Err(Error::episode(
                    ep.meta.id.clone(),
                    format!("it already exists in {}", self.root.display()),
                ));
            }
            if ep.meta.task.data_task() != self.config.task {
                return Err(Error::episode(
                    ep.meta.id.clone(),
                    format!("a {} episode; this project holds {}", ep.meta.task, self.config.task),
                ));
            }
        }
        let mut metas = Vec::with_capacity(episodes.len());
        for ep in episodes {
            let mut ep = ep.clone();
            ep.meta.content_hash = ep.content_hash();
            write_atomic(&self.episode_path(&ep.meta.id), &encode_episode(&ep)?)?;
            metas.push(ep.meta);
        }
        self.episodes.extend(metas);
        self.write_index()
    }

    /// Removes every episode for which `remove` is true: first from the index, then its file.
    pub fn remove_episodes(&mut self, remove: impl Fn(&EpisodeMeta) -> bool) -> Result<usize> {
        let (gone, kept): (Vec<_>, Vec<_>) = self.episodes.drain(..).partition(|m| remove(m));
        self.episodes = kept;
        self.write_index()?;
        for m in &gone {
            let path = self.episode_path(&m.id);
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
        }
        Ok(gone.len())
    }

    fn write_index(&self) -> Result<()> {
        let index = self.root.join("episodes").join("index.json");
        let text = serde_json::to_vec(&self.episodes).map_err(|e| Error::encode(index.display(), e))?;
        write_atomic(&index, &text)
    }

    /// The content hashes of episodes `a` and `b` as a label records them (empty where the
    /// project has none).
    pub fn content_of(&self, a: &str, b: &str) -> Vec<String> {
        let hash = |id: &str| self.episode_meta(id).map(|m| m.content_hash.clone()).unwrap_or_default();
        let (ha, hb) = (hash(a), hash(b));
        if ha.is_empty() || hb.is_empty() { Vec::new() } else { vec![ha, hb] }
    }

    /// The active pairs of `store` a reward model trains on, and the ids of the stale ones it
    /// leaves out ([`Self::is_stale`]).
    pub fn training_pairs<'a>(&self, store: &'a super::PreferenceStore) -> (Vec<&'a super::PairRecord>, Vec<String>) {
        let (stale, fresh): (Vec<_>, Vec<_>) = store.active_pairs().into_iter().partition(|p| self.is_stale(p));
        (fresh, stale.iter().map(|p| p.id.clone()).collect())
    }

    /// Whether `pair` was judged on other content than the project's episodes now hold (an
    /// episode regenerated or replaced since); false where either side has no hash.
    pub fn is_stale(&self, pair: &super::PairRecord) -> bool {
        let now = self.content_of(&pair.a, &pair.b);
        pair.content.len() == 2 && now.len() == 2 && pair.content != now
    }

    /// The project's preference store file.
    pub fn prefs_path(&self) -> PathBuf {
        self.root.join("preferences.jsonl")
    }

    /// Saves the drawable scene of the project's task.
    pub fn save_scene(&self, scene: &SceneDesc) -> Result<()> {
        write_json(&self.root.join("scene.json"), scene)
    }

    /// Loads the drawable scene.
    pub fn scene(&self) -> Result<SceneDesc> {
        read_json(&self.root.join("scene.json"), "scene description")
    }
}
