//! LeRobot datasets, in the two layouts of LeRobot's documentation:
//! - v3.0: `meta/info.json`, `meta/episodes/chunk-*/file-*.parquet` (one row per episode: length,
//!   which data file, which video file and from which timestamp), `data/chunk-*/file-*.parquet`
//!   with several episodes per file, `videos/<camera>/chunk-*/file-*.mp4`;
//! - v2.1: `meta/info.json`, `meta/episodes.jsonl`, one parquet file and one mp4 per episode.
//!
//! Paths come from `info.json`'s `data_path` and `video_path` templates.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::columns::{f64_column, float_rows, int_column, read_parquet, string_lists};
use super::{
    Camera, DatasetInfo, Format, ImportOptions, ObsKey, Read, check_finite, check_fps, check_frame, check_total,
    inside, pick,
};
use crate::data::{CameraRef, Episode, Origin, read_json};
use crate::{Error, Result};

/// The layouts this reader knows.
const VERSIONS: [&str; 2] = ["v2.1", "v3.0"];
const ACTION_KEY: &str = "action";
const DEFAULT_STATE_KEY: &str = "observation.state";
/// LeRobot's per-row bookkeeping columns: read for the layout, never data to import.
const BOOKKEEPING: [&str; 5] = ["timestamp", "frame_index", "episode_index", "index", "task_index"];

#[derive(Deserialize)]
struct Info {
    codebase_version: String,
    fps: f32,
    data_path: String,
    #[serde(default)]
    video_path: Option<String>,
    #[serde(default = "default_chunks_size")]
    chunks_size: u64,
    features: BTreeMap<String, Feature>,
    #[serde(default)]
    robot_type: Option<String>,
}

fn default_chunks_size() -> u64 {
    1000
}

#[derive(Deserialize)]
struct Feature {
    dtype: String,
    #[serde(default)]
    shape: Vec<usize>,
}

/// One episode as the metadata lists it.
struct Listed {
    index: u64,
    length: usize,
    data_file: PathBuf,
    /// Camera, mp4 file, timestamp of the episode's first frame in it.
    videos: Vec<(String, PathBuf, f64)>,
    /// The episode's tasks, in the dataset's words.
    tasks: Vec<String>,
}

pub(super) fn read(root: &Path, options: &ImportOptions, progress: &dyn Fn(usize, usize)) -> Result<Read> {
    let info_file = root.join("meta").join("info.json");
    if !info_file.is_file() {
        return Err(Error::bad_file(root, "no meta/info.json (not a LeRobot dataset folder)"));
    }
    let mut info: Info = read_json(&info_file, "LeRobot info.json")?;
    info.fps = check_fps(info.fps, &info_file)?;
    if !VERSIONS.contains(&info.codebase_version.as_str()) {
        return Err(Error::bad_file(
            &info_file,
            format!(
                "codebase_version {} is not a layout this fpl reads ({}); convert it with LeRobot's own tools",
                info.codebase_version,
                VERSIONS.join(", ")
            ),
        ));
    }
    let state_keys = options.obs_keys.clone().unwrap_or_else(|| vec![DEFAULT_STATE_KEY.to_owned()]);
    let vector_width = |key: &str| -> Result<usize> {
        let f = info.features.get(key).ok_or_else(|| {
            Error::bad_file(&info_file, format!("no feature '{key}' (features: {})", feature_names(&info)))
        })?;
        match f.shape.as_slice() {
            [d] if *d > super::MAX_DIM => Err(Error::bad_file(
                &info_file,
                format!("feature '{key}' declares {d} values per row (at most {})", super::MAX_DIM),
            )),
            [d] => Ok(*d),
            s => Err(Error::bad_file(&info_file, format!("feature '{key}' has shape {s:?}, not one vector"))),
        }
    };
    let obs_keys: Vec<ObsKey> =
        state_keys.iter().map(|k| Ok(ObsKey { name: k.clone(), dim: vector_width(k)? })).collect::<Result<_>>()?;
    let action_dim = vector_width(ACTION_KEY)?;
    // Cameras: `video` features (mp4 files) and `image` features (a PNG per row of the data files).
    let all_cameras: Vec<Camera> = info
        .features
        .iter()
        .filter(|(_, f)| f.dtype == "video" || f.dtype == "image")
        .map(|(k, f)| {
            let (h, w) = frame_size(f);
            let (h, w) = check_frame(h, w, k, &info_file)?;
            Ok((k.clone(), h, w))
        })
        .collect::<Result<_>>()?;
    let chosen = pick(
        options.cameras.as_ref(),
        all_cameras,
        |v| v.0.as_str(),
        &info_file,
        |c, known| format!("no video or image feature '{c}' (camera features: {known})"),
    )?;
    let is_video = |c: &Camera| info.features.get(&c.0).is_some_and(|f| f.dtype == "video");
    let (cameras, images): (Vec<Camera>, Vec<Camera>) = chosen.iter().cloned().partition(is_video);
    if !cameras.is_empty() && info.video_path.is_none() {
        return Err(Error::bad_file(&info_file, "video features but no video_path"));
    }
    let not_imported: Vec<String> = info
        .features
        .keys()
        .filter(|k| {
            !obs_keys.iter().any(|o| &o.name == *k)
                && k.as_str() != ACTION_KEY
                && !chosen.iter().any(|c| &c.0 == *k)
                && !BOOKKEEPING.contains(&k.as_str())
        })
        .cloned()
        .collect();
    let listed = if info.codebase_version == "v3.0" {
        list_v3(root, &info, &cameras)?
    } else {
        list_v21(root, &info, &cameras)?
    };
    if let Some(i) = first_duplicate(&listed) {
        return Err(Error::bad_file(root.join("meta"), format!("episode {i} is listed twice")));
    }
    let mut by_file: BTreeMap<&Path, Vec<&Listed>> = BTreeMap::new();
    for l in &listed {
        by_file.entry(l.data_file.as_path()).or_default().push(l);
    }
    // Every video must exist and hold its episodes' frames (probed once per file).
    let mut video_secs: BTreeMap<&Path, f64> = BTreeMap::new();
    for l in &listed {
        for (cam, mp4, from) in &l.videos {
            if !mp4.is_file() {
                return Err(Error::bad_file(mp4, format!("missing (camera {cam} of episode {})", l.index)));
            }
            let secs = match video_secs.get(mp4.as_path()) {
                Some(s) => *s,
                None => *video_secs.entry(mp4).or_insert(super::frames::video_seconds(mp4)?),
            };
            let need = from + l.length as f64 / f64::from(info.fps);
            // Half a frame of slack: containers round their durations.
            if secs + 0.5 / f64::from(info.fps) < need {
                return Err(Error::bad_file(
                    mp4,
                    format!(
                        "{secs:.2} s of video, but episode {} ({} frames from {from:.2} s) needs {need:.2} s",
                        l.index, l.length
                    ),
                ));
            }
        }
    }
    let mut episodes = Vec::with_capacity(listed.len());
    let mut total = 0;
    for (file, eps) in by_file {
        let rows = read_rows(file, &obs_keys, action_dim)?;
        // Each episode's (frame, row) pairs, grouped in one pass over the file's rows.
        let mut by_episode: HashMap<i64, Vec<(i64, usize)>> = HashMap::new();
        for (r, (&e, &f)) in rows.episode.iter().zip(&rows.frame).enumerate() {
            by_episode.entry(e).or_default().push((f, r));
        }
        for l in eps {
            let mine = by_episode.remove(&i64::try_from(l.index).unwrap_or(i64::MAX)).unwrap_or_default();
            let e = episode(l, mine, &rows, file, &obs_keys, action_dim, info.fps, &cameras, &images)?;
            total = check_total(total, &e, file)?;
            episodes.push(e);
            progress(episodes.len(), listed.len());
        }
    }
    episodes.sort_by_key(|e| e.meta.origin.as_ref().map_or(0, |o| o.episode_index));
    Ok(Read {
        episodes,
        not_imported,
        info: DatasetInfo {
            format: Format::Lerobot,
            source: root.display().to_string(),
            obs_keys,
            action_key: ACTION_KEY.into(),
            action_dim,
            fps: info.fps,
            cameras: cameras.iter().chain(&images).map(|c| c.0.clone()).collect(),
            last_obs_repeated: true,
            env_args: None,
            codebase_version: Some(info.codebase_version),
            robot_type: info.robot_type,
        },
    })
}

fn feature_names(info: &Info) -> String {
    info.features.keys().map(String::as_str).collect::<Vec<_>>().join(", ")
}

/// (height, width) of a video feature of shape [H, W, C] (LeRobot's order); (0, 0) without one.
fn frame_size(f: &Feature) -> (u64, u64) {
    match f.shape.as_slice() {
        [h, w, ..] => (*h as u64, *w as u64),
        _ => (0, 0),
    }
}

/// `template` with each `{name}` or `{name:0Nd}` replaced by its value.
fn fill(template: &str, values: &[(&str, String)]) -> String {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else { break };
        let field = &rest[open + 1..open + close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        match values.iter().find(|(n, _)| *n == name) {
            Some((_, v)) => {
                let width: usize = spec.trim_start_matches('0').trim_end_matches('d').parse().unwrap_or(0);
                let pad = if spec.starts_with('0') { '0' } else { ' ' };
                for _ in v.len()..width {
                    out.push(pad);
                }
                out.push_str(v);
            }
            None => out.push_str(&rest[open..=open + close]),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

/// v3.0: one row per episode in `meta/episodes/chunk-*/file-*.parquet`.
fn list_v3(root: &Path, info: &Info, cameras: &[Camera]) -> Result<Vec<Listed>> {
    let dir = root.join("meta").join("episodes");
    let mut files = Vec::new();
    for chunk in sorted_entries(&dir)? {
        if chunk.is_dir() {
            files.extend(sorted_entries(&chunk)?.into_iter().filter(|p| p.extension().is_some_and(|e| e == "parquet")));
        }
    }
    if files.is_empty() {
        return Err(Error::bad_file(&dir, "no episode metadata (chunk-*/file-*.parquet)"));
    }
    let mut out = Vec::new();
    for file in &files {
        for batch in read_parquet(file)? {
            let index = int_column(&batch, "episode_index", file)?;
            let length = int_column(&batch, "length", file)?;
            let chunk = int_column(&batch, "data/chunk_index", file)?;
            let fidx = int_column(&batch, "data/file_index", file)?;
            let tasks = string_lists(&batch, "tasks");
            let mut cams = Vec::new();
            for (c, _, _) in cameras {
                cams.push((
                    c,
                    int_column(&batch, &format!("videos/{c}/chunk_index"), file)?,
                    int_column(&batch, &format!("videos/{c}/file_index"), file)?,
                    f64_column(&batch, &format!("videos/{c}/from_timestamp"), file)?,
                ));
            }
            let info_file = root.join("meta").join("info.json");
            for r in 0..batch.num_rows() {
                let data_file = inside(
                    root,
                    &fill(
                        &info.data_path,
                        &[("chunk_index", chunk[r].to_string()), ("file_index", fidx[r].to_string())],
                    ),
                    &info_file,
                )?;
                let mut videos = Vec::new();
                for (c, vc, vf, from) in &cams {
                    let path = info.video_path.as_deref().unwrap_or_default();
                    let values = [
                        ("video_key", (*c).clone()),
                        ("chunk_index", vc[r].to_string()),
                        ("file_index", vf[r].to_string()),
                    ];
                    let mp4 = inside(root, &fill(path, &values), &info_file)?;
                    if !(from[r].is_finite() && from[r] >= 0.0) {
                        return Err(Error::bad_file(
                            file,
                            format!("camera {c}: from_timestamp {} is not a time >= 0", from[r]),
                        ));
                    }
                    videos.push(((*c).clone(), mp4, from[r]));
                }
                out.push(Listed {
                    index: u64::try_from(index[r]).map_err(|_| Error::bad_file(file, "negative episode_index"))?,
                    length: usize::try_from(length[r]).map_err(|_| Error::bad_file(file, "negative length"))?,
                    data_file,
                    videos,
                    tasks: tasks.as_ref().and_then(|t| t.get(r).cloned()).unwrap_or_default(),
                });
            }
        }
    }
    Ok(out)
}

/// v2.1: `meta/episodes.jsonl`, a JSON object per episode.
fn list_v21(root: &Path, info: &Info, cameras: &[Camera]) -> Result<Vec<Listed>> {
    #[derive(Deserialize)]
    struct Line {
        episode_index: u64,
        length: usize,
        #[serde(default)]
        tasks: Vec<String>,
    }
    let file = root.join("meta").join("episodes.jsonl");
    let info_file = root.join("meta").join("info.json");
    let text = std::fs::read_to_string(&file).map_err(|e| Error::io(&file, e))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let l: Line = serde_json::from_str(line).map_err(|e| Error::bad_file(&file, format!("line {}: {e}", n + 1)))?;
        let chunk = (l.episode_index / info.chunks_size.max(1)).to_string();
        let data_file = inside(
            root,
            &fill(&info.data_path, &[("episode_chunk", chunk.clone()), ("episode_index", l.episode_index.to_string())]),
            &info_file,
        )?;
        let videos = cameras
            .iter()
            .map(|(c, _, _)| {
                let values = [
                    ("episode_chunk", chunk.clone()),
                    ("video_key", c.clone()),
                    ("episode_index", l.episode_index.to_string()),
                ];
                let mp4 = inside(root, &fill(info.video_path.as_deref().unwrap_or_default(), &values), &info_file)?;
                Ok((c.clone(), mp4, 0.0))
            })
            .collect::<Result<_>>()?;
        out.push(Listed { index: l.episode_index, length: l.length, data_file, videos, tasks: l.tasks });
    }
    Ok(out)
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| Error::io(dir, e)))
        .collect::<Result<_>>()?;
    v.sort();
    Ok(v)
}

/// The rows of one data file: per row its episode and frame, the state (keys side by side) and
/// the action.
struct Rows {
    episode: Vec<i64>,
    frame: Vec<i64>,
    state: Vec<f32>,
    action: Vec<f32>,
}

fn read_rows(file: &Path, obs_keys: &[ObsKey], action_dim: usize) -> Result<Rows> {
    if !file.is_file() {
        return Err(Error::bad_file(file, "missing (info.json's data_path names it)"));
    }
    let obs_dim: usize = obs_keys.iter().map(|k| k.dim).sum();
    let mut rows = Rows { episode: Vec::new(), frame: Vec::new(), state: Vec::new(), action: Vec::new() };
    for batch in read_parquet(file)? {
        let n = batch.num_rows();
        rows.episode.extend(int_column(&batch, "episode_index", file)?);
        rows.frame.extend(int_column(&batch, "frame_index", file)?);
        let mut state = vec![0.0f32; n * obs_dim];
        let mut col = 0;
        for k in obs_keys {
            let (w, v) = float_rows(&batch, &k.name, file)?;
            if w != k.dim {
                return Err(Error::bad_file(
                    file,
                    format!("column '{}': {w} values per row, info.json says {}", k.name, k.dim),
                ));
            }
            for r in 0..n {
                state[r * obs_dim + col..r * obs_dim + col + w].copy_from_slice(&v[r * w..(r + 1) * w]);
            }
            col += w;
        }
        let (w, action) = float_rows(&batch, ACTION_KEY, file)?;
        if w != action_dim {
            return Err(Error::bad_file(
                file,
                format!("column 'action': {w} values per row, info.json says {action_dim}"),
            ));
        }
        rows.state.extend(state);
        rows.action.extend(action);
    }
    check_finite(&rows.state, file, "state")?;
    check_finite(&rows.action, file, "action")?;
    Ok(rows)
}

/// Episode `l` from the data file's `rows`; `mine` is its (frame index, row) pairs.
#[allow(clippy::too_many_arguments, reason = "one episode's rows and what the import chose")]
fn episode(
    l: &Listed,
    mut mine: Vec<(i64, usize)>,
    rows: &Rows,
    file: &Path,
    obs_keys: &[ObsKey],
    action_dim: usize,
    fps: f32,
    cameras: &[Camera],
    images: &[Camera],
) -> Result<Episode> {
    let obs_dim: usize = obs_keys.iter().map(|k| k.dim).sum();
    mine.sort_unstable();
    if mine.len() != l.length {
        return Err(Error::bad_file(
            file,
            format!("episode {} has {} rows here, its metadata says {} frames", l.index, mine.len(), l.length),
        ));
    }
    if let Some(k) = mine.iter().enumerate().position(|(k, (f, _))| *f != k as i64) {
        return Err(Error::bad_file(file, format!("episode {}: frame {k} is missing or repeated", l.index)));
    }
    if l.length == 0 {
        return Err(Error::bad_file(file, format!("episode {} has no frames", l.index)));
    }
    let len = l.length;
    let mut observations = Vec::with_capacity((len + 1) * obs_dim);
    let mut actions = Vec::with_capacity(len * action_dim);
    for &(_, r) in &mine {
        observations.extend_from_slice(&rows.state[r * obs_dim..(r + 1) * obs_dim]);
        actions.extend_from_slice(&rows.action[r * action_dim..(r + 1) * action_dim]);
    }
    // No state follows the last action: the final observation repeats the last one.
    let last = observations[(len - 1) * obs_dim..].to_vec();
    observations.extend(last);
    let mut refs = Vec::new();
    for ((cam, h, w), (_, mp4, from)) in cameras.iter().zip(&l.videos) {
        refs.push(CameraRef {
            name: cam.clone(),
            file: mp4.display().to_string(),
            from_timestamp: *from,
            width: *w,
            height: *h,
            row: None,
        });
    }
    // Image features: the episode's frames are its rows of this data file, which must follow
    // one another (a frame is found by its row).
    let first_row = mine.first().map_or(0, |&(_, r)| r);
    if !images.is_empty() && mine.iter().enumerate().any(|(k, &(_, r))| r != first_row + k) {
        return Err(Error::bad_file(file, format!("episode {}: its rows do not follow one another", l.index)));
    }
    for (cam, h, w) in images {
        refs.push(CameraRef {
            name: cam.clone(),
            file: file.display().to_string(),
            from_timestamp: 0.0,
            width: *w,
            height: *h,
            row: Some(first_row as u64),
        });
    }
    let key = format!("episode_{:06}", l.index);
    let origin = Origin {
        file: file.display().to_string(),
        episode_index: l.index,
        key: key.clone(),
        fps,
        reward_sum: None,
        cameras: refs,
        tasks: l.tasks.clone(),
    };
    Ok(super::imported_episode(key, origin, [len, obs_dim, action_dim], None, observations, actions))
}

/// The first episode index the metadata lists twice.
fn first_duplicate(listed: &[Listed]) -> Option<u64> {
    let mut seen = HashSet::new();
    listed.iter().map(|l| l.index).find(|&i| !seen.insert(i))
}

#[cfg(test)]
mod tests {
    use super::fill;

    #[test]
    fn path_templates_are_filled_as_python_formats_them() {
        let v3 = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
        assert_eq!(
            fill(v3, &[("chunk_index", "0".into()), ("file_index", "12".into())]),
            "data/chunk-000/file-012.parquet"
        );
        let v21 = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4";
        assert_eq!(
            fill(
                v21,
                &[
                    ("episode_chunk", "1".into()),
                    ("video_key", "observation.images.front".into()),
                    ("episode_index", "1234".into())
                ]
            ),
            "videos/chunk-001/observation.images.front/episode_001234.mp4"
        );
    }
}
