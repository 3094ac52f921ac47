//! The open project as the workbench holds it: the project index, the drawable scene, what the
//! preference store says, and the reward scores for the most-uncertain queue. Opened off the UI thread.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fpl_core::axes::{normalize, vocabulary};
use fpl_core::data::{
    AnnotatorSummary, AxisAgreement, Episode, PairRecord, PreferenceStore, Project, SceneDesc, read_json,
};
use fpl_core::oracle::sampler_key;
use fpl_core::reward::folder::{RewardStats, Scores, current_model, model_dir};

use crate::store_worker::StoreWorker;

/// Everything read when a project is opened (built on a worker thread, then handed to the UI).
pub struct LoadedProject {
    pub project: Arc<Project>,
    pub scene: Result<SceneDesc, String>,
    pub store: PreferenceStore,
    /// Problems that do not stop the project from opening (bad store lines, missing episode files).
    pub warnings: Vec<String>,
    /// Standardised per-axis scores of the current reward model, if one was trained.
    pub scores: Option<BTreeMap<String, Vec<f32>>>,
    /// Seconds it took to open.
    pub open_secs: f64,
    /// The observation channels' names of an imported dataset (`dataset.json`; empty otherwise).
    pub channels: Vec<String>,
    /// Steps per second: the recording's rate of an imported dataset, else the tasks' 20 Hz.
    pub rate_hz: f64,
    /// The confirmed policy axes' phrasings, normalised, to their axis's name (empty before
    /// `fpl axes --confirm`).
    pub axis_names: HashMap<String, String>,
}

/// Phrasing (normalised) to the name of the policy axis it belongs to.
fn axis_names(root: &Path) -> Result<HashMap<String, String>, String> {
    let axes = fpl_core::axes::PolicyAxes::load(root).map_err(|e| e.to_string())?;
    Ok(axes
        .into_iter()
        .flat_map(|a| a.axes)
        .flat_map(|g| {
            let name = normalize(&g.name);
            g.phrasings.into_iter().map(move |p| (normalize(&p), name.clone()))
        })
        .collect())
}

/// Opens the project in `root`; the error is a readable sentence naming the file at fault.
pub fn load_project(root: &Path) -> Result<LoadedProject, String> {
    let start = std::time::Instant::now();
    let project = Project::open(root).map_err(|e| format!("cannot open {}: {e}", root.display()))?;
    let scene = project.scene().map_err(|e| format!("the 3D view has no scene: {e}"));
    let store = PreferenceStore::open(&project.prefs_path()).map_err(|e| format!("preferences: {e}"))?;
    let mut warnings: Vec<String> =
        store.problems().iter().map(|p| format!("{}: {p}", store.path().display())).collect();
    let episodes_dir = project.root().join("episodes");
    let missing: Vec<&str> = project
        .episodes()
        .iter()
        .filter(|m| !episodes_dir.join(format!("{}.safetensors", m.id)).is_file())
        .map(|m| m.id.as_str())
        .collect();
    if !missing.is_empty() {
        warnings.push(format!(
            "{}: {} episode files are missing (first: {}.safetensors)",
            episodes_dir.display(),
            missing.len(),
            missing[0]
        ));
    }
    let scores = load_scores(project.root()).unwrap_or_else(|e| {
        warnings.push(e);
        None
    });
    let info = fpl_core::data::DatasetInfo::read(project.root()).unwrap_or_else(|e| {
        warnings.push(e.to_string());
        None
    });
    let channels = info.as_ref().map(fpl_core::data::DatasetInfo::channel_names).unwrap_or_default();
    let axis_names = axis_names(project.root()).unwrap_or_else(|e| {
        warnings.push(e);
        HashMap::new()
    });
    let rate_hz = info.map_or(crate::annotate::timeline::STEPS_PER_SEC, |i| f64::from(i.fps));
    Ok(LoadedProject {
        project: Arc::new(project),
        scene,
        store,
        warnings,
        scores,
        open_secs: start.elapsed().as_secs_f64(),
        channels,
        rate_hz,
        axis_names,
    })
}

/// Standardised scores (r - mu) / sigma of the current reward model, without loading its network.
pub fn load_scores(root: &Path) -> Result<Option<BTreeMap<String, Vec<f32>>>, String> {
    let Some(name) = current_model(root) else { return Ok(None) };
    fpl_core::data::check_id("the current reward model's name", &name).map_err(|e| e.to_string())?;
    let dir = model_dir(root, &name);
    let stats: RewardStats = read_json(&dir.join("stats.json"), "model statistics").map_err(|e| e.to_string())?;
    let scores: Scores = read_json(&dir.join("scores.json"), "scores").map_err(|e| e.to_string())?;
    let z = scores
        .returns
        .into_iter()
        .map(|(id, r)| {
            let z = r
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let (mu, sigma) =
                        (stats.mu.get(i).copied().unwrap_or(0.0), stats.sigma.get(i).copied().unwrap_or(1.0));
                    (v - mu) / if sigma > 0.0 { sigma } else { 1.0 }
                })
                .collect();
            (id, z)
        })
        .collect();
    Ok(Some(z))
}

/// Where the episodes' recorded steps come from: the project folder, or memory (a web bundle).
#[derive(Clone)]
pub enum EpisodeSource {
    Folder(Arc<Project>),
    Memory(Arc<HashMap<String, Episode>>),
}

impl EpisodeSource {
    /// The episode `id`; the error names it.
    pub fn load(&self, id: &str) -> Result<Episode, String> {
        match self {
            Self::Folder(project) => project.load_episode(id).map_err(|e| format!("episode {id}: {e}")),
            Self::Memory(episodes) => {
                episodes.get(id).cloned().ok_or_else(|| format!("episode {id}: not in the bundle"))
            }
        }
    }
}

/// The open project on the UI thread.
pub struct Workspace {
    pub project: Arc<Project>,
    /// The episodes' steps (poses for playback).
    pub episodes: EpisodeSource,
    pub scene: Result<Arc<SceneDesc>, String>,
    pub store: StoreWorker,
    /// Active pairs of the store (kept current by the store worker's replies).
    pub active_pairs: Vec<PairRecord>,
    pub warnings: Vec<String>,
    pub scores: Option<Arc<BTreeMap<String, Vec<f32>>>>,
    pub open_secs: f64,
    /// The observation channels' names where the project knows them (imported datasets).
    pub channels: Vec<String>,
    /// Steps per second of the project's episodes.
    pub rate_hz: f64,
    /// Where camera frames come from when the view cannot decode them itself (a bundle's frames,
    /// `fpl serve`'s); None: read from the dataset's files (native).
    pub frames: Option<Box<dyn crate::frames::FrameFeed>>,
    /// The axis vocabulary of the active pairs (phrasing, count), most used first.
    vocab: Vec<(String, usize)>,
    /// Per annotator and per axis agreement of the active pairs (the Annotators panel).
    annotators: Vec<AnnotatorSummary>,
    agreement: Vec<AxisAgreement>,
    /// Phrasing to policy-axis name ([`LoadedProject::axis_names`]).
    axis_names: HashMap<String, String>,
    /// Per episode, the marks of the active pairs' labels: (axis, first step, last step), the
    /// axis its policy axis's name where the phrasing belongs to one, else the phrasing normalised.
    marks: HashMap<String, Vec<(String, usize, usize)>>,
}

impl Workspace {
    /// Takes over a loaded project; the store moves to its worker thread.
    pub fn new(loaded: LoadedProject, ctx: &egui::Context) -> Self {
        let active_pairs: Vec<PairRecord> = loaded.store.active_pairs().into_iter().cloned().collect();
        let mut ws = Self {
            vocab: Vec::new(),
            annotators: Vec::new(),
            agreement: Vec::new(),
            axis_names: loaded.axis_names,
            marks: HashMap::new(),
            episodes: EpisodeSource::Folder(Arc::clone(&loaded.project)),
            project: loaded.project,
            scene: loaded.scene.map(Arc::new),
            store: StoreWorker::spawn(loaded.store, ctx.clone()),
            active_pairs: Vec::new(),
            warnings: loaded.warnings,
            scores: loaded.scores.map(Arc::new),
            open_secs: loaded.open_secs,
            channels: loaded.channels,
            rate_hz: loaded.rate_hz,
            frames: None,
        };
        ws.set_active_pairs(active_pairs);
        ws
    }

    /// A project held in memory (the web build): its index, scene, episodes, store and scores.
    pub fn in_memory(
        project: Project,
        scene: Option<SceneDesc>,
        episodes: HashMap<String, Episode>,
        store: StoreWorker,
        scores: Option<BTreeMap<String, Vec<f32>>>,
    ) -> Self {
        let active_pairs = store.active_pairs().unwrap_or_default();
        let rate_hz = project
            .episodes()
            .iter()
            .find_map(|m| m.origin.as_ref().map(|o| f64::from(o.fps)))
            .filter(|f| f.is_finite() && *f > 0.0)
            .unwrap_or(crate::annotate::timeline::STEPS_PER_SEC);
        let mut ws = Self {
            vocab: Vec::new(),
            annotators: Vec::new(),
            agreement: Vec::new(),
            axis_names: HashMap::new(),
            marks: HashMap::new(),
            project: Arc::new(project),
            episodes: EpisodeSource::Memory(Arc::new(episodes)),
            scene: scene.map(Arc::new).ok_or_else(|| "the bundle has no scene (an imported dataset)".to_owned()),
            store,
            active_pairs: Vec::new(),
            warnings: Vec::new(),
            scores: scores.map(Arc::new),
            open_secs: 0.0,
            channels: Vec::new(),
            // An imported dataset's episodes play at the recording's rate.
            rate_hz,
            frames: None,
        };
        ws.set_active_pairs(active_pairs);
        ws
    }

    /// The project folder.
    pub fn root(&self) -> &Path {
        self.project.root()
    }

    /// The project folder, owned.
    pub fn root_buf(&self) -> PathBuf {
        self.project.root().to_path_buf()
    }

    /// Unordered pairs `annotator` has labelled (active ones).
    pub fn done_pairs(&self, annotator: &str) -> HashSet<(String, String)> {
        self.active_pairs.iter().filter(|p| p.annotator == annotator).map(|p| sampler_key(&p.a, &p.b)).collect()
    }

    /// The axis vocabulary (normalised phrasing, count), most used first.
    pub fn vocabulary(&self) -> &[(String, usize)] {
        &self.vocab
    }

    /// Per annotator: pairs, labels, seconds per label, labels per axis.
    pub fn annotators(&self) -> &[AnnotatorSummary] {
        &self.annotators
    }

    /// Per axis: agreement between annotators on the pairs several judged.
    pub fn agreement(&self) -> &[AxisAgreement] {
        &self.agreement
    }

    /// Takes the store's active pairs after a write or a reload (and what is derived from them,
    /// computed here once rather than every frame).
    pub fn set_active_pairs(&mut self, pairs: Vec<PairRecord>) {
        self.vocab = vocabulary(pairs.iter());
        let axis_of = |t: &str| normalize(t);
        self.annotators = fpl_core::data::annotators(&pairs, &axis_of);
        self.agreement = fpl_core::data::agreement(&pairs, &axis_of);
        self.marks.clear();
        for p in &pairs {
            for l in p.labels.iter().filter(|l| !l.marks.is_empty()) {
                let text = normalize(&l.axis);
                let axis = self.axis_names.get(&text).cloned().unwrap_or(text);
                for m in &l.marks {
                    let episode = if m.side == fpl_core::data::Side::A { &p.a } else { &p.b };
                    let (first, last) = m.span();
                    self.marks.entry(episode.clone()).or_default().push((axis.clone(), first, last));
                }
            }
        }
        self.active_pairs = pairs;
    }

    /// The marks put on `axis` (a policy axis's name or a phrasing) of episode `episode` in the
    /// active pairs: (first step, last step).
    pub fn marks_on(&self, episode: &str, axis: &str) -> Vec<(usize, usize)> {
        let text = normalize(axis);
        let key = self.axis_names.get(&text).unwrap_or(&text);
        self.marks
            .get(episode)
            .into_iter()
            .flatten()
            .filter(|(a, ..)| a == key)
            .map(|&(_, first, last)| (first, last))
            .collect()
    }

    /// Number of labels over all active pairs.
    pub fn label_count(&self) -> usize {
        self.active_pairs.iter().map(|p| p.labels.len()).sum()
    }
}
