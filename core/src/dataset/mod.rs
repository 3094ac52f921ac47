//! Datasets in and out: `fpl import` makes a project from a robomimic HDF5 file or a LeRobot
//! dataset (v2.1 or v3.0), and labels go back out as a parquet table keyed by the dataset's own
//! episode indices. Native only (libhdf5, parquet).
//!
//! An imported project is a project like any other, of the task [`TaskKind::Dataset`]: one
//! episode file per dataset episode, `episodes/index.json` with each episode's length, fps, source
//! file and index ([`crate::data::Origin`]), and `dataset.json` ([`DatasetInfo`]) with what was read
//! and how. It has no scene, no simulator and no oracle. Camera frames stay in the dataset's files
//! and are read on demand ([`frames`]).
//!
//! Layout of the episode arrays: robomimic has `N` actions and `N` observations plus `next_obs`;
//! the episode gets `len = N` and the last `next_obs` row as its final observation. A LeRobot
//! episode has `N` frames of (state, action) and no state after the last action; it gets
//! `len = N` with the last state repeated as the final observation (`last_obs_repeated`).

pub mod ceiling;
mod columns;
pub mod export;
pub mod frames;
mod lerobot;
mod robomimic;

use std::path::{Path, PathBuf};

pub use crate::data::{DATASET_FILE, DatasetFormat as Format, DatasetInfo, ObsKey};
use crate::data::{Episode, EpisodeMeta, Origin, Outcome, PROJECT_FILE, Project, Source, TaskKind, write_json};
use crate::{Error, Result};

/// What to read from the dataset.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportOptions {
    /// robomimic: the low-dim observation keys, concatenated in this order (default: every key of
    /// `obs/` with at most two dimensions, sorted by name). LeRobot: the state columns (default
    /// `observation.state`).
    pub obs_keys: Option<Vec<String>>,
    /// The cameras to keep (default: every image key of robomimic's `obs/`, every video feature of
    /// LeRobot's `info.json`).
    pub cameras: Option<Vec<String>>,
}

/// A camera the dataset has: its name, frame height and width.
type Camera = (String, u32, u32);

/// What a dataset reader returns: every episode in memory, and what it read.
struct Read {
    episodes: Vec<Episode>,
    info: DatasetInfo,
    /// The dataset's features that became neither state, action nor camera.
    not_imported: Vec<String>,
}

/// What an import made.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportReport {
    pub project: PathBuf,
    pub format: Format,
    pub episodes: usize,
    pub steps: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub cameras: Vec<String>,
    /// Features of the dataset left out (neither state, action nor camera).
    pub not_imported: Vec<String>,
}

impl std::fmt::Display for ImportReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "imported {} {} episodes ({} steps; observations {}-D, actions {}-D",
            self.episodes,
            self.format.name(),
            self.steps,
            self.obs_dim,
            self.action_dim
        )?;
        if self.cameras.is_empty() {
            f.write_str("; no camera")?;
        } else {
            write!(f, "; cameras {}", self.cameras.join(", "))?;
        }
        write!(f, ") into {}", self.project.display())?;
        if !self.not_imported.is_empty() {
            write!(f, "; not imported: {}", self.not_imported.join(", "))?;
        }
        Ok(())
    }
}

/// The first bytes of every HDF5 file (its superblock signature at offset 0, where robomimic's
/// writers put it).
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// The format of the dataset at `source`: an HDF5 file is robomimic, a folder holding
/// `meta/info.json` is LeRobot; anything else is an error that says what was found.
pub fn detect(source: &Path) -> Result<Format> {
    if source.is_dir() {
        if source.join("meta").join("info.json").is_file() {
            return Ok(Format::Lerobot);
        }
        return Err(Error::bad_file(source, "a folder without meta/info.json: not a LeRobot dataset's root"));
    }
    let mut head = [0u8; 8];
    let read = std::fs::File::open(source)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
        .map_err(|e| Error::io(source, e));
    match read {
        Ok(()) if &head == HDF5_SIGNATURE => Ok(Format::Robomimic),
        Ok(()) => Err(Error::bad_file(source, "neither an HDF5 file (robomimic) nor a LeRobot dataset folder")),
        Err(_) if source.is_file() => {
            Err(Error::bad_file(source, "too short to be an HDF5 file, and not a LeRobot dataset folder"))
        }
        Err(e) => Err(e),
    }
}

/// Imports the dataset at `source` into a new project at `project`. Everything is read and
/// checked first and written into a temporary folder beside `project`, which is renamed into
/// place at the end: a file that cannot be read leaves nothing behind, and an existing project
/// is never touched.
pub fn import(format: Format, source: &Path, project: &Path, options: &ImportOptions) -> Result<ImportReport> {
    import_with_progress(format, source, project, options, &|_, _| ())
}

/// [`import`], calling `progress(done, total)` after each episode is read.
pub fn import_with_progress(
    format: Format,
    source: &Path,
    project: &Path,
    options: &ImportOptions,
    progress: &dyn Fn(usize, usize),
) -> Result<ImportReport> {
    if project.join(PROJECT_FILE).exists() {
        return Err(Error::bad_file(project, "a project already exists here; import into a new folder"));
    }
    if project.is_dir() && std::fs::read_dir(project).map_err(|e| Error::io(project, e))?.next().is_some() {
        return Err(Error::bad_file(project, "the folder exists and is not empty; import into a new folder"));
    }
    let read = read_checked(format, source, options, progress)?;
    let report = ImportReport {
        project: project.to_path_buf(),
        format,
        episodes: read.episodes.len(),
        steps: read.episodes.iter().map(|e| e.meta.len).sum(),
        obs_dim: read.info.obs_keys.iter().map(|k| k.dim).sum(),
        action_dim: read.info.action_dim,
        cameras: read.info.cameras.clone(),
        not_imported: read.not_imported.clone(),
    };
    let staging = staging_folder(project)?;
    let written = (|| {
        let mut p = Project::create(&staging, TaskKind::Dataset)?;
        p.add_episodes(&read.episodes)?;
        write_json(&staging.join(DATASET_FILE), &read.info)
    })();
    let moved = written.and_then(|()| {
        if project.is_dir() {
            std::fs::remove_dir(project).map_err(|e| Error::io(project, e))?;
        }
        std::fs::rename(&staging, project).map_err(|e| Error::io(project, e))
    });
    if let Err(e) = moved {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    Ok(report)
}

/// Reads and checks the dataset at `source` as [`import`] does, and writes nothing: the number
/// of episodes an import would bring in (the fuzzing of the readers runs many of these in one
/// process).
pub fn check(format: Format, source: &Path, options: &ImportOptions) -> Result<usize> {
    Ok(read_checked(format, source, options, &|_, _| ())?.episodes.len())
}

/// The dataset read whole and checked, at least one episode in it.
fn read_checked(
    format: Format,
    source: &Path,
    options: &ImportOptions,
    progress: &dyn Fn(usize, usize),
) -> Result<Read> {
    let source = std::path::absolute(source).map_err(|e| Error::io(source, e))?;
    let read = match format {
        Format::Robomimic => robomimic::read(&source, options, progress)?,
        Format::Lerobot => lerobot::read(&source, options, progress)?,
    };
    if read.episodes.is_empty() {
        return Err(Error::bad_file(&source, "the dataset holds no episodes"));
    }
    Ok(read)
}

/// An imported episode of `len` steps: `len + 1` observations of `obs_dim` values and `len`
/// actions, row-major; no bodies, no simulator outcome; a first success where the dataset says.
fn imported_episode(
    id: String,
    origin: Origin,
    [len, obs_dim, action_dim]: [usize; 3],
    first_success_step: Option<usize>,
    observations: Vec<f32>,
    actions: Vec<f32>,
) -> Episode {
    let meta = EpisodeMeta {
        seed: origin.episode_index,
        len,
        obs_dim,
        action_dim,
        n_bodies: 0,
        success: first_success_step.is_some(),
        outcome: Outcome::Unknown,
        first_success_step,
        origin: Some(origin),
        ..EpisodeMeta::new(id, TaskKind::Dataset, Source::Imported)
    };
    Episode { meta, observations, actions, poses: Vec::new() }
}

/// `.NAME.importing-PID` beside `project`, emptied if a killed import left one.
fn staging_folder(project: &Path) -> Result<PathBuf> {
    let name = project
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a folder name to import into", project.display())))?;
    let parent = project.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let staging = parent.join(format!(".{}.importing-{}", name.to_string_lossy(), std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
    }
    Ok(staging)
}

/// The items of `have` named in `asked`, in its order (all of `have` for None); a name it lacks is
/// refused with `file` and `lacks(name, known names)`.
fn pick<T: Clone>(
    asked: Option<&Vec<String>>,
    have: Vec<T>,
    name: impl Fn(&T) -> &str,
    file: &Path,
    lacks: impl Fn(&str, &str) -> String,
) -> Result<Vec<T>> {
    let Some(asked) = asked else { return Ok(have) };
    asked
        .iter()
        .map(|a| {
            have.iter().find(|h| name(h) == a).cloned().ok_or_else(|| {
                let known: Vec<&str> = have.iter().map(&name).collect();
                Error::bad_file(file, lacks(a, &known.join(", ")))
            })
        })
        .collect()
}

/// Checks that every value read is finite: a NaN in the data would poison every model trained on
/// it, so it is refused with the file and the key.
fn check_finite(values: &[f32], file: &Path, what: &str) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(Error::bad_file(file, format!("{what}: value {i} is {} (not a finite number)", values[i]))),
        None => Ok(()),
    }
}

/// The largest camera frame side imported (pixels): a declared 60000 x 60000 frame would need
/// 11 GB per decoded frame.
pub const MAX_FRAME_SIDE: u32 = 8192;
/// The widest vector key imported (values per step).
pub const MAX_DIM: usize = 4096;
/// The most values one key of one episode may hold (256 MB of f32): sizes declared in a file's
/// metadata are checked against it before anything is allocated.
pub const MAX_VALUES: usize = 1 << 26;

/// A vector key's declared size (`steps` rows of `dim` values), checked against [`MAX_DIM`] and
/// [`MAX_VALUES`] before anything is allocated; `what` names the key.
fn check_size(steps: usize, dim: usize, what: &str, file: &Path) -> Result<()> {
    if dim > MAX_DIM || steps.checked_mul(dim).is_none_or(|n| n > MAX_VALUES) {
        return Err(Error::bad_file(
            file,
            format!(
                "{what}: declares {steps} rows of {dim} values (at most {MAX_DIM} per row and {MAX_VALUES} in all)"
            ),
        ));
    }
    Ok(())
}

/// The most values (observations and actions, f32) one import holds in memory: 2 GiB.
pub const MAX_TOTAL_VALUES: usize = 1 << 29;

/// `total` values read so far plus episode `e`'s, refused past [`MAX_TOTAL_VALUES`].
fn check_total(total: usize, e: &Episode, file: &Path) -> Result<usize> {
    let total = total + e.observations.len() + e.actions.len();
    if total > MAX_TOTAL_VALUES {
        return Err(Error::bad_file(
            file,
            format!("the dataset holds more than {MAX_TOTAL_VALUES} values (2 GiB): import a part of it"),
        ));
    }
    Ok(total)
}

/// The highest recording rate accepted (frames per second).
pub const MAX_FPS: f32 = 10_000.0;

/// A dataset's recording rate, checked: finite, above 0 and at most [`MAX_FPS`] (every later
/// command divides by it, and a NaN is written as null into index.json, which no command reads).
fn check_fps(fps: f32, file: &Path) -> Result<f32> {
    if fps.is_finite() && fps > 0.0 && fps <= MAX_FPS {
        Ok(fps)
    } else {
        Err(Error::bad_file(file, format!("fps is {fps}: a recording rate must be above 0 and at most {MAX_FPS}")))
    }
}

/// A camera frame size, checked against [`MAX_FRAME_SIDE`]; `camera` names it in the error.
fn check_frame(height: u64, width: u64, camera: &str, file: &Path) -> Result<(u32, u32)> {
    let side = u64::from(MAX_FRAME_SIDE);
    if height == 0 || width == 0 || height > side || width > side {
        return Err(Error::bad_file(
            file,
            format!("camera '{camera}': frames of {height} x {width} pixels (each side 1 to {side})"),
        ));
    }
    Ok((height as u32, width as u32))
}

/// `rel`, a path the dataset's metadata names, joined to the dataset folder `root`; refused
/// (naming `file`, where the metadata is) when it is absolute, climbs out with `..`, or resolves
/// (links included) outside `root`: an import reads only the dataset it was pointed at.
fn inside(root: &Path, rel: &str, file: &Path) -> Result<PathBuf> {
    use std::path::Component;
    let path = Path::new(rel);
    let outside =
        || Error::bad_file(file, format!("names '{rel}', which lies outside the dataset folder {}", root.display()));
    if path.components().any(|c| !matches!(c, Component::Normal(_) | Component::CurDir)) {
        return Err(outside());
    }
    let joined = root.join(path);
    // Resolve the longest part that exists: a link anywhere on the way counts.
    let mut probe = joined.as_path();
    while !probe.exists() {
        match probe.parent() {
            Some(p) => probe = p,
            None => return Ok(joined),
        }
    }
    let (real, real_root) = (probe.canonicalize(), root.canonicalize());
    match (real, real_root) {
        (Ok(r), Ok(base)) if r.starts_with(&base) => Ok(joined),
        (Ok(_), Ok(_)) => Err(outside()),
        (Err(e), _) => Err(Error::io(probe, e)),
        (_, Err(e)) => Err(Error::io(root, e)),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use std::path::Path;

    #[test]
    fn metadata_paths_stay_inside_the_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("ds");
        std::fs::create_dir_all(root.join("data")).unwrap();
        std::fs::create_dir_all(dir.path().join("elsewhere")).unwrap();
        let meta = Path::new("info.json");
        assert!(super::inside(&root, "data/chunk-000/file-000.parquet", meta).is_ok());
        for bad in ["/etc/passwd", "../elsewhere/file.parquet", "data/../../elsewhere/x"] {
            let e = super::inside(&root, bad, meta).unwrap_err().to_string();
            assert!(e.contains("info.json") && e.contains("outside the dataset"), "{bad}: {e}");
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(dir.path().join("elsewhere"), root.join("videos")).unwrap();
            let e = super::inside(&root, "videos/cam/file-000.mp4", meta).unwrap_err().to_string();
            assert!(e.contains("outside the dataset"), "{e}");
        }
    }

    #[test]
    fn rates_and_frame_sizes_are_checked() {
        let f = Path::new("info.json");
        for bad in [0.0, -5.0, f32::NAN, f32::INFINITY, 1e30] {
            assert!(super::check_fps(bad, f).unwrap_err().to_string().contains("fps"), "{bad}");
        }
        assert!((super::check_fps(30.0, f).unwrap() - 30.0).abs() < 1e-6);
        assert!(super::check_frame(60_000, 60_000, "front", f).unwrap_err().to_string().contains("front"));
        assert!(super::check_frame(0, 64, "front", f).is_err());
        assert_eq!(super::check_frame(480, 640, "front", f).unwrap(), (480, 640));
        let e = super::check_size(10, 1 << 36, "data/demo_0/actions", f).unwrap_err().to_string();
        assert!(e.contains("data/demo_0/actions") && e.contains("at most"), "{e}");
        assert!(super::check_size(usize::MAX, 2, "x", f).is_err(), "an overflowing product");
        assert!(super::check_size(500, 50, "x", f).is_ok());
    }
}
