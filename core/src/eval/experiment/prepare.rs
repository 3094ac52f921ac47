//! The projects an experiment seed works in: the demos, and per label kind a copy of them with
//! oracle labels, confirmed policy axes and a trained reward model. Each folder is finished
//! with a stamp file; a folder without one (a killed run) is wiped and built again.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::axes::{DEFAULT_THRESHOLD, EmbeddingCache, PolicyAxes, TextEncoder, suggest_groups, vocabulary};
use crate::data::{Episode, PreferenceStore, Project, TaskKind};
use crate::methods::Labels;
use crate::oracle::{Oracle, OracleConfig, annotate, task_axes};
use crate::reward::{self, RewardOptions};
use crate::{Error, Result};

/// The file that marks a finished folder; it holds how long building it took.
pub const STAMP: &str = "experiment-stage.json";

/// What a finished stage records.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct StageStamp {
    pub seconds: f64,
    /// Per phase (demos, labels, reward, ...) seconds.
    pub phases: Vec<(String, f64)>,
}

/// Reads a folder's stamp, if it was finished.
pub fn finished(dir: &Path) -> Option<StageStamp> {
    crate::data::read_json(&dir.join(STAMP), "stage stamp").ok()
}

/// Marks `dir` finished.
pub fn stamp(dir: &Path, s: &StageStamp) -> Result<()> {
    crate::data::write_json(&dir.join(STAMP), s)
}

/// Removes an unfinished folder (one without a stamp) so it can be built from scratch. A stamp
/// that is there but cannot be read is an error naming it, never a reason to delete a folder
/// other processes may be reading (a passing NFS error, a damaged file).
pub fn clear_unfinished(dir: &Path) -> Result<()> {
    let path = dir.join(STAMP);
    match std::fs::metadata(&path) {
        Ok(_) => {
            let _: StageStamp = crate::data::read_json(&path, "stage stamp")?;
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if dir.exists() {
                std::fs::remove_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            }
            Ok(())
        }
        Err(e) => Err(Error::io(&path, e)),
    }
}

/// Confirms the suggested policy axes of the project's labels and embeds every text the reward
/// model needs; the embeddings are saved in the project, so the next call (the iterative loop
/// calls this every round) embeds only texts it has not seen.
pub fn confirm_axes(project: &Project, encoder: &TextEncoder) -> Result<EmbeddingCache> {
    let store = PreferenceStore::open(&project.prefs_path())?;
    let mut cache = EmbeddingCache::load(project.root())?;
    let vocab = vocabulary(store.active_pairs());
    let texts: Vec<&str> = vocab.iter().map(|(t, _)| t.as_str()).collect();
    cache.ensure(&texts, encoder)?;
    let groups = suggest_groups(&vocab, cache.map(), DEFAULT_THRESHOLD);
    PolicyAxes { axes: groups }.save(project.root())?;
    let needed = reward::needed_texts(project)?;
    let refs: Vec<&str> = needed.iter().map(String::as_str).collect();
    cache.ensure(&refs, encoder)?;
    cache.save()?;
    Ok(cache)
}

/// The settings of the labelled projects of one seed.
pub struct LabelSpec<'a> {
    pub pairs: usize,
    pub seed: u64,
    pub reward: &'a RewardOptions,
}

/// Builds (or reuses) a project in `dir` holding `episodes`, labelled as `labels` asks with a
/// reward model trained on them. Returns the project and, when it was built now, the stage's
/// timings.
pub fn labelled_project(
    dir: &Path,
    task: TaskKind,
    episodes: &[Episode],
    labels: Labels,
    spec: &LabelSpec<'_>,
    encoder: &dyn Fn() -> Result<TextEncoder>,
) -> Result<(Project, Option<StageStamp>)> {
    clear_unfinished(dir)?;
    if finished(dir).is_some() {
        return Ok((Project::open(dir)?, None));
    }
    let started = std::time::Instant::now();
    let mut project = Project::create(dir, task)?;
    project.set_demo_seed(Some(spec.seed))?;
    project.add_episodes(episodes)?;
    let mut phases = Vec::new();
    if labels != Labels::None {
        let t = std::time::Instant::now();
        let k = task_axes(task).len();
        let (single, n) = match labels {
            Labels::Single { match_comparisons: true } => (true, spec.pairs * k),
            Labels::Single { match_comparisons: false } => (true, spec.pairs),
            _ => (false, spec.pairs),
        };
        let mut oracle = Oracle::new(
            task,
            OracleConfig { single, mistake_rate: 0.0, seed: spec.seed, marks: 0.0, descriptive: false },
        );
        let pool: Vec<String> = episodes.iter().map(|e| e.meta.id.clone()).collect();
        annotate(&project, &pool, &mut oracle, n, spec.seed)?;
        let cache = confirm_axes(&project, &encoder()?)?;
        phases.push(("labels".to_owned(), t.elapsed().as_secs_f64()));
        let t = std::time::Instant::now();
        let ropts = RewardOptions { seed: spec.seed, ..spec.reward.clone() };
        reward::train_project(&project, &ropts, cache.map(), &mut |_| {})?;
        phases.push(("reward".to_owned(), t.elapsed().as_secs_f64()));
    }
    let s = StageStamp { seconds: started.elapsed().as_secs_f64(), phases };
    stamp(dir, &s)?;
    Ok((project, Some(s)))
}

/// The folder of one (task, seed) under the experiment's work folder.
pub fn seed_dir(out: &Path, task: TaskKind, seed: usize) -> PathBuf {
    out.join("work").join(task.name()).join(format!("seed-{seed}"))
}

#[cfg(test)]
mod tests {
    #[test]
    fn only_a_folder_without_a_stamp_is_wiped_and_a_damaged_stamp_is_an_error() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let half = dir.path().join("half");
        std::fs::create_dir_all(&half).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(half.join("episode.json"), "{}").unwrap_or_else(|e| panic!("{e}"));
        super::clear_unfinished(&half).unwrap_or_else(|e| panic!("{e}"));
        assert!(!half.exists(), "no stamp: built again from scratch");
        let done = dir.path().join("done");
        std::fs::create_dir_all(&done).unwrap_or_else(|e| panic!("{e}"));
        super::stamp(&done, &super::StageStamp::default()).unwrap_or_else(|e| panic!("{e}"));
        super::clear_unfinished(&done).unwrap_or_else(|e| panic!("{e}"));
        assert!(done.exists(), "finished: kept");
        std::fs::write(done.join(super::STAMP), "{ not json").unwrap_or_else(|e| panic!("{e}"));
        let err = super::clear_unfinished(&done).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains(super::STAMP) && err.contains("stage stamp"), "{err}");
        assert!(done.exists(), "a damaged stamp never deletes the folder");
    }
}
