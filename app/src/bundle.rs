//! The project bundle the web build opens: one file (`<project>.fplweb`) that `fpl export-web`
//! writes. It is a safetensors container, the project's own format: the manifest (settings,
//! episode index, scene, the store's entries, the current reward model's statistics and
//! standardised scores) as JSON in the header, each episode's safetensors bytes as a `U8` tensor
//! `episode/<id>`, and the model's per-step curves g as an `F32` tensor `curves/<id>`
//! (`[axes, tokens]`), so the browser needs neither the simulator nor the network. With
//! `fpl export-web --frames`, an imported episode's cameras too, as JPEG frames (`crate::frames`).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use fpl_core::data::{Episode, EpisodeMeta, Project, ProjectConfig, SceneDesc, StoreEntry, decode_episode};
use fpl_core::reward::folder::RewardStats;
#[cfg(feature = "native")]
use safetensors::tensor::Dtype;
use safetensors::tensor::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::inspect::ModelCurves;
use crate::store_worker::{PersistHook, StoreWorker};
use crate::workspace::Workspace;

/// The `format` field of every manifest.
pub const BUNDLE_FORMAT: &str = "fpl-web-bundle";
/// Schema version written into the manifest; newer bundles are refused with a message.
pub const BUNDLE_SCHEMA: u32 = 1;
/// The safetensors header key that holds the manifest.
const MANIFEST_KEY: &str = "fpl_web_bundle";
/// The file name extension `fpl export-web` uses.
pub const BUNDLE_EXT: &str = "fplweb";

/// The reward model a bundle's curves come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    pub name: String,
    pub stats: RewardStats,
    pub stride: usize,
    pub text: bool,
}

/// What a bundle says about its project (the JSON in the header).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub schema_version: u32,
    /// The project folder's name.
    pub name: String,
    /// Names the bundle's episodes (browser storage is kept per id).
    pub bundle_id: String,
    pub exported_by: String,
    pub config: ProjectConfig,
    pub episodes: Vec<EpisodeMeta>,
    /// The drawable scene (None for an imported dataset: its episodes show their state plots).
    #[serde(default)]
    pub scene: Option<SceneDesc>,
    /// The project's preference store when exported (the vocabulary and the labelled pairs).
    pub prefs: Vec<StoreEntry>,
    /// Standardised per-axis scores of the current reward model (the most-uncertain queue).
    pub scores: Option<BTreeMap<String, Vec<f32>>>,
    pub model: Option<ModelInfo>,
}

/// A bundle read into memory.
pub struct Bundle {
    pub manifest: Manifest,
    pub episodes: HashMap<String, Episode>,
    /// Episode id -> one curve g per axis of the manifest's model.
    pub curves: HashMap<String, Vec<Vec<f32>>>,
    /// The imported episodes' camera frames, where the bundle has them.
    pub frames: crate::frames::BundleFrames,
}

impl Bundle {
    /// The folder name the bundle's project stands in for (drafts are kept per project).
    pub fn root(&self) -> PathBuf {
        PathBuf::from(format!("/bundle/{}", self.manifest.bundle_id))
    }

    /// The workspace of the bundle's project, its store in memory holding the project's entries
    /// and `added` (restored from browser storage); `persist` sees every change to the added ones.
    /// Also the model with its precomputed curves, when the project had one.
    pub fn into_workspace(
        self,
        added: Vec<StoreEntry>,
        persist: PersistHook,
    ) -> Result<(Workspace, Option<ModelCurves>), String> {
        let root = self.root();
        let m = self.manifest;
        let project = Project::from_parts(root, m.config, m.episodes).map_err(|e| e.to_string())?;
        let model = m
            .model
            .map(|info| ModelCurves::precomputed(&project, info.name, info.stats, info.stride, info.text, self.curves));
        let store = StoreWorker::in_memory(m.prefs, added, persist);
        let mut ws = Workspace::in_memory(project, m.scene, self.episodes, store, m.scores);
        if !self.frames.strips.is_empty() {
            ws.frames = Some(Box::new(self.frames));
        }
        Ok((ws, model))
    }
}

fn not_a_bundle(detail: impl std::fmt::Display) -> String {
    format!("not an FPL project bundle (a .{BUNDLE_EXT} file written by `fpl export-web --project DIR`): {detail}")
}

/// Reads a bundle; the error is a sentence for the page (not a bundle, a newer schema, a bad part).
pub fn parse_bundle(bytes: &[u8]) -> Result<Bundle, String> {
    let (_, header) =
        SafeTensors::read_metadata(bytes).map_err(|e| not_a_bundle(format!("no safetensors header ({e})")))?;
    let json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(MANIFEST_KEY))
        .ok_or_else(|| not_a_bundle(format!("no '{MANIFEST_KEY}' manifest in the header")))?;
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| not_a_bundle(format!("bad manifest: {e}")))?;
    if value.get("format").and_then(serde_json::Value::as_str) != Some(BUNDLE_FORMAT) {
        return Err(not_a_bundle(format!("the manifest's format is not '{BUNDLE_FORMAT}'")));
    }
    let schema = value.get("schema_version").and_then(serde_json::Value::as_u64).unwrap_or(0);
    if schema > u64::from(BUNDLE_SCHEMA) {
        return Err(format!(
            "this bundle has schema version {schema}, newer than this page understands ({BUNDLE_SCHEMA}): \
             export it with the same fpl version as this page, or update the page"
        ));
    }
    let manifest: Manifest = serde_json::from_value(value).map_err(|e| format!("bad bundle manifest: {e}"))?;
    if manifest.config.schema_version > fpl_core::data::SCHEMA_VERSION {
        return Err(format!(
            "the bundle's project has schema version {}, newer than this page understands ({})",
            manifest.config.schema_version,
            fpl_core::data::SCHEMA_VERSION
        ));
    }
    check_manifest(&manifest)?;
    let st = SafeTensors::deserialize(bytes).map_err(not_a_bundle)?;
    let mut episodes = HashMap::new();
    for meta in &manifest.episodes {
        let name = format!("episode/{}", meta.id);
        let t = st.tensor(&name).map_err(|e| format!("bundle: episode {} is missing ({e})", meta.id))?;
        let ep = decode_episode(t.data(), Path::new(&name)).map_err(|e| format!("bundle: {e}"))?;
        if !ep.meta.same_shape(meta) {
            return Err(format!(
                "bundle: {name} holds episode {}, the manifest lists {}",
                ep.meta.shape(),
                meta.shape()
            ));
        }
        episodes.insert(meta.id.clone(), ep);
    }
    let k = manifest.model.as_ref().map_or(0, |m| m.stats.axes.len());
    let mut curves = HashMap::new();
    for (name, t) in st.tensors() {
        let Some(id) = name.strip_prefix("curves/") else { continue };
        let c = fpl_core::reward::curves::decode(&t, Some(k)).map_err(|e| format!("bundle: tensor {name} {e}"))?;
        curves.insert(id.to_owned(), c);
    }
    let frames = read_frames(&st, &manifest)?;
    Ok(Bundle { manifest, episodes, curves, frames })
}

/// The bundle's camera frames: for each `frames/<episode>/<camera>` tensor its `frame_ends`, of
/// an episode and camera the manifest has.
fn read_frames(st: &SafeTensors<'_>, manifest: &Manifest) -> Result<crate::frames::BundleFrames, String> {
    let mut out = crate::frames::BundleFrames::default();
    for (name, t) in st.tensors() {
        let Some((id, cam)) = name.strip_prefix("frames/").and_then(|r| r.rsplit_once('/')) else { continue };
        let bad = |why: String| format!("bundle: tensor {name}: {why}");
        let meta = manifest.episodes.iter().find(|m| m.id == id).ok_or_else(|| bad("no such episode".into()))?;
        let cameras = meta.origin.as_ref().map_or(0, |o| o.cameras.len());
        let camera: usize = cam.parse().ok().filter(|c| *c < cameras).ok_or_else(|| bad("no such camera".into()))?;
        let (_, ends_name) = crate::frames::tensor_names(id, camera);
        let ends = st.tensor(&ends_name).map_err(|e| bad(format!("no {ends_name} ({e})")))?;
        if t.dtype() != safetensors::Dtype::U8 || ends.dtype() != safetensors::Dtype::U32 {
            return Err(bad("frames must be U8 and their ends U32".into()));
        }
        let strip = crate::frames::Strip::from_parts(t.data().to_vec(), ends.data()).map_err(bad)?;
        out.strips.insert((id.to_owned(), camera), strip);
    }
    Ok(out)
}

/// The manifest's parts against each other: episode ids that can name files, once each, with
/// sizes under the caps; the model's statistics one finite mu and positive sigma per axis; the
/// scores one finite value per axis.
fn check_manifest(m: &Manifest) -> Result<(), String> {
    let mut seen = std::collections::HashSet::new();
    for (i, e) in m.episodes.iter().enumerate() {
        if let Some(p) = fpl_core::data::id_problem(&e.id) {
            return Err(format!("bundle: episode {i} of the manifest: {p}"));
        }
        if !seen.insert(e.id.as_str()) {
            return Err(format!("bundle: episode '{}' is listed twice", e.id));
        }
        e.check_dims().map_err(|p| format!("bundle: episode '{}': {p}", e.id))?;
    }
    let k = match &m.model {
        Some(info) => {
            let k = info.stats.axes.len();
            if let Some(p) = info.stats.problem(k) {
                return Err(format!("bundle: model '{}': {p}", info.name));
            }
            if info.stride == 0 {
                return Err(format!("bundle: model '{}': stride 0", info.name));
            }
            Some(k)
        }
        None => None,
    };
    for (id, z) in m.scores.iter().flatten() {
        if k.is_some_and(|k| z.len() != k) || z.iter().any(|v| !v.is_finite()) {
            return Err(format!("bundle: the scores of episode '{id}' do not fit the model's axes or are not finite"));
        }
    }
    Ok(())
}

/// A short stable id of a project's episodes (FNV-1a over the ids), for the bundle id.
pub fn episodes_hash(episodes: &[EpisodeMeta]) -> String {
    fpl_core::data::fnv1a_hex(episodes.iter().map(|m| m.id.as_str()))
}

/// Writes the bundle of the project in `root` (native: reads the folder and its current model),
/// with its cameras' frames when `with_frames`.
#[cfg(feature = "native")]
pub fn export_bundle(root: &Path, with_frames: bool) -> anyhow::Result<Vec<u8>> {
    let project = Project::open(root)?;
    let scene = project_scene(&project)?;
    let store = fpl_core::data::PreferenceStore::open(&project.prefs_path())?;
    let model = if fpl_core::reward::current_model(root).is_some() {
        Some(crate::inspect::load_model(&project, None).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    let scores = crate::workspace::load_scores(root).map_err(anyhow::Error::msg)?;
    let name = root.file_name().and_then(|n| n.to_str()).unwrap_or("project").to_owned();
    let id = format!("{name}-{}", episodes_hash(project.episodes()));
    let parts = BundleParts {
        name,
        bundle_id: id,
        scene,
        prefs: store.entries().to_vec(),
        scores,
        model: model.as_ref(),
        frames: with_frames,
    };
    write_bundle(&project, project.episodes(), parts)
}

/// The project's scene for a bundle: required of a simulated task's project, None for an
/// imported dataset (it has none).
#[cfg(feature = "native")]
pub fn project_scene(project: &Project) -> anyhow::Result<Option<SceneDesc>> {
    use anyhow::Context as _;
    if !project.task().has_simulator() {
        return Ok(None);
    }
    let scene = project.scene().with_context(|| format!("{}: the project has no scene", project.root().display()))?;
    Ok(Some(scene))
}

/// What a bundle holds besides its episodes.
#[cfg(feature = "native")]
pub struct BundleParts<'a> {
    pub name: String,
    pub bundle_id: String,
    pub scene: Option<SceneDesc>,
    pub prefs: Vec<StoreEntry>,
    pub scores: Option<BTreeMap<String, Vec<f32>>>,
    pub model: Option<&'a ModelCurves>,
    /// Put the episodes' camera frames in ([`crate::frames::BUNDLE_SIDE`]).
    pub frames: bool,
}

/// The bundle of `episodes` of `project` (all of them, or a few: `fpl serve` sends a bundle per
/// pair) with `parts`; the model's curves go in for the episodes it has them for.
#[cfg(feature = "native")]
pub fn write_bundle(project: &Project, episodes: &[EpisodeMeta], parts: BundleParts<'_>) -> anyhow::Result<Vec<u8>> {
    use safetensors::tensor::TensorView;

    let model = parts.model;
    let manifest = Manifest {
        format: BUNDLE_FORMAT.into(),
        schema_version: BUNDLE_SCHEMA,
        bundle_id: parts.bundle_id,
        name: parts.name,
        exported_by: format!("fpl {}", fpl_core::VERSION),
        config: project.config().clone(),
        episodes: episodes.iter().map(portable).collect(),
        scene: parts.scene,
        prefs: parts.prefs,
        scores: parts.scores,
        model: model.map(|m| ModelInfo {
            name: m.name().to_owned(),
            stats: m.stats.clone(),
            stride: m.stride(),
            text: m.is_text(),
        }),
    };
    let mut blobs: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    for meta in episodes {
        let mut ep = project.load_episode(&meta.id)?;
        ep.meta = portable(&ep.meta);
        let bytes = fpl_core::data::encode_episode(&ep)?;
        blobs.push((format!("episode/{}", meta.id), Dtype::U8, vec![bytes.len()], bytes));
        if let Some(c) = model.and_then(|m| m.curves.get(&meta.id)) {
            let width = c.first().map_or(0, Vec::len);
            anyhow::ensure!(c.iter().all(|g| g.len() == width), "episode {}: curves of unequal length", meta.id);
            let data: Vec<u8> = c.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            blobs.push((format!("curves/{}", meta.id), Dtype::F32, vec![c.len(), width], data));
        }
        let cameras = if parts.frames { meta.origin.as_ref().map_or(0, |o| o.cameras.len()) } else { 0 };
        for camera in 0..cameras {
            let strip =
                crate::frames::encode_strip(meta, camera, crate::frames::BUNDLE_SIDE, crate::frames::BUNDLE_QUALITY)?;
            let n = strip.len();
            let (data, ends) = strip.into_parts();
            let (frames, ends_name) = crate::frames::tensor_names(&meta.id, camera);
            blobs.push((frames, Dtype::U8, vec![data.len()], data));
            blobs.push((ends_name, Dtype::U32, vec![n], ends));
        }
    }
    let views = blobs
        .iter()
        .map(|(name, dtype, shape, data)| Ok((name.as_str(), TensorView::new(*dtype, shape.clone(), data)?)))
        .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
    let info = HashMap::from([(MANIFEST_KEY.to_owned(), serde_json::to_string(&manifest)?)]);
    Ok(safetensors::serialize(views, Some(info))?)
}

/// `meta` as a bundle carries it: an imported episode's dataset files by their file names only
/// (the page reads no files, and a bundle leaves this machine: served to annotators, or sent).
#[cfg(feature = "native")]
fn portable(meta: &EpisodeMeta) -> EpisodeMeta {
    let name = |f: &str| Path::new(f).file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut m = meta.clone();
    if let Some(o) = &mut m.origin {
        o.file = name(&o.file);
        for c in &mut o.cameras {
            c.file = name(&c.file);
        }
    }
    m
}
