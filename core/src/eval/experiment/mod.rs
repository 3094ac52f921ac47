//! `fpl experiment`: every method from scratch per seed (demos, labels, reward, policy,
//! evaluation on held-out seeds), the paper's simulation table (section 5, Tables 2, 5, 6).
//!
//! Layout of the output folder:
//! - `config.json`: the settings; a rerun with other settings is refused (never mixed).
//! - `work/<task>/seed-<s>/`: the projects of a seed (`demos`, `multi`, `single`, `single-k`,
//!   `filtered`), each finished with a stamp (see [`prepare`]).
//! - `runs/<task>/seed-<s>/<method>.json`: one finished (task, seed, method) unit. A killed run
//!   restarts at the first unit without its file; half-built folders are rebuilt.
//! - `results.csv`, `results.json`, `table.md`: written from every finished unit.

mod prepare;
mod report;
mod unit;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use prepare::{StageStamp, confirm_axes};
pub use report::{Row, mean_se, rows, table_markdown, write_reports};
pub use unit::{EpisodeSummary, EvalResult, UnitResult};

use crate::data::TaskKind;
use crate::methods::Method;
use crate::{Error, Result};

/// The settings of an experiment (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentConfig {
    pub tasks: Vec<TaskKind>,
    pub seeds: usize,
    pub methods: Vec<String>,
    /// Demos per seed (paper: 200 Bimodal Square, 300 Object Rearrangement); None: the paper's.
    pub demos: Option<usize>,
    /// Preference pairs for FPL (paper: 100 / 70); None: the paper's.
    pub pairs: Option<usize>,
    /// Rollouts of the BC policy that Filtered BC may add (its successful ones).
    pub rollouts: usize,
    pub eval_episodes: usize,
    /// Policy training steps; None: each task's settings file (`methods::task_settings`).
    #[serde(default)]
    pub policy_steps: Option<usize>,
    pub reward_epochs: usize,
    /// Motion-history lags of the policy (`policy::Inputs::history`).
    pub history: Vec<usize>,
}

impl ExperimentConfig {
    /// The paper's sizes for `tasks`, every method, `seeds` seeds.
    pub fn paper(tasks: Vec<TaskKind>, seeds: usize) -> Self {
        Self {
            tasks,
            seeds,
            methods: Method::ALL.iter().map(|m| m.name().to_owned()).collect(),
            demos: None,
            pairs: None,
            rollouts: 100,
            eval_episodes: 50,
            policy_steps: None,
            reward_epochs: 50,
            history: Vec::new(),
        }
    }

    /// Checks the settings; errors say which one is wrong.
    pub fn validate(&self) -> Result<Vec<Method>> {
        if self.seeds == 0 {
            return Err(Error::Invalid("--seeds must be at least 1".into()));
        }
        if self.tasks.is_empty() {
            return Err(Error::Invalid("no task to run".into()));
        }
        if let Some(t) = self.tasks.iter().find(|t| **t == TaskKind::BimodalSquareInverted) {
            return Err(Error::Invalid(format!(
                "task {t}: the inverted evaluation is part of bimodal-square; run that task"
            )));
        }
        if self.eval_episodes == 0 || self.policy_steps == Some(0) {
            return Err(Error::Invalid("--eval-episodes and --policy-steps must be at least 1".into()));
        }
        if self.demos.is_some_and(|d| d < 2) || self.pairs == Some(0) {
            return Err(Error::Invalid("--demos must be at least 2 and --pairs at least 1".into()));
        }
        let methods = self.methods.iter().map(|m| Method::parse(m)).collect::<Result<Vec<_>>>()?;
        if methods.is_empty() {
            return Err(Error::Invalid("no method to run".into()));
        }
        Ok(methods)
    }

    /// Demos of `task` per seed.
    pub fn demos_of(&self, task: TaskKind) -> usize {
        self.demos.unwrap_or(match task {
            TaskKind::ObjectRearrangement => 300,
            _ => 200,
        })
    }

    /// FPL's preference pairs for `task`.
    pub fn pairs_of(&self, task: TaskKind) -> usize {
        self.pairs.unwrap_or(match task {
            TaskKind::ObjectRearrangement => 70,
            _ => 100,
        })
    }
}

/// Where the config of an experiment folder is.
pub fn config_path(out: &Path) -> PathBuf {
    out.join("config.json")
}

/// Takes the experiment folder's lock (`out/.lock`, held until the returned file is dropped or
/// the process ends, however it ends): a second run on the same folder is refused instead of
/// deleting the first one's stage folders under it.
pub fn lock_folder(out: &Path) -> Result<std::fs::File> {
    let path = out.join(".lock");
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(|e| Error::io(&path, e))?;
    match file.try_lock() {
        Ok(()) => {
            use std::io::Write as _;
            file.set_len(0).map_err(|e| Error::io(&path, e))?;
            writeln!(file, "{}", std::process::id()).map_err(|e| Error::io(&path, e))?;
            Ok(file)
        }
        Err(std::fs::TryLockError::WouldBlock) => {
            let pid = std::fs::read_to_string(&path).unwrap_or_default();
            Err(Error::Invalid(format!(
                "{}: another fpl experiment (process {}) is running on this folder; wait for it or use another --out",
                out.display(),
                pid.trim()
            )))
        }
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
    }
}

/// Saves `config` into a new folder, or checks it against the one saved there.
pub fn open_folder(out: &Path, config: &ExperimentConfig) -> Result<()> {
    let path = config_path(out);
    if path.exists() {
        let saved: ExperimentConfig = crate::data::read_json(&path, "experiment config")?;
        if saved != *config {
            let a = serde_json::to_value(&saved).unwrap_or_default();
            let b = serde_json::to_value(config).unwrap_or_default();
            let diff: Vec<String> = a
                .as_object()
                .into_iter()
                .flatten()
                .filter(|(k, v)| b.get(k.as_str()) != Some(v))
                .map(|(k, v)| format!("{k} (saved {v}, now {})", b.get(k.as_str()).cloned().unwrap_or_default()))
                .collect();
            return Err(Error::Invalid(format!(
                "{} holds an experiment with other settings: {}; use another --out or the same settings",
                out.display(),
                diff.join(", ")
            )));
        }
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::data::write_json(&path, config)
}

/// Runs every unfinished (task, seed, method) unit, then writes the reports. The (task, seed)
/// groups are shared out over `jobs` threads (a group's shared stages stay on one thread).
/// `log` gets one line per step.
pub fn run(out: &Path, config: &ExperimentConfig, jobs: usize, log: &(dyn Fn(&str) + Sync)) -> Result<Vec<UnitResult>> {
    let methods = config.validate()?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let _lock = lock_folder(out)?;
    open_folder(out, config)?;
    let started = std::time::Instant::now();
    let started_unix_ms = crate::data::now_unix_ms();
    let computed = std::sync::atomic::AtomicUsize::new(0);
    let groups: Vec<(TaskKind, usize)> =
        config.tasks.iter().flat_map(|&t| (0..config.seeds).map(move |s| (t, s))).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failure: std::sync::Mutex<Option<Error>> = std::sync::Mutex::new(None);
    let (next, failure_ref, computed_ref, groups_ref, methods_ref) = (&next, &failure, &computed, &groups, &methods);
    std::thread::scope(|scope| {
        let jobs = jobs.clamp(1, groups.len().max(1));
        for _ in 0..jobs {
            scope.spawn(move || {
                // With several jobs, each job's candle work (its parallel maps, and its matrix
                // products when RAYON_NUM_THREADS=1, as `fpl experiment` sets it) stays on its own
                // thread instead of queueing in the global pool that all jobs share.
                let pool = (jobs > 1).then(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok()).flatten();
                let work = || loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(&(task, seed)) = groups_ref.get(i) else { break };
                    if failure_ref.lock().is_ok_and(|f| f.is_some()) {
                        break;
                    }
                    if let Err(e) = run_group(out, config, task, seed, methods_ref, computed_ref, log) {
                        if let Ok(mut f) = failure_ref.lock() {
                            f.get_or_insert(e);
                        }
                        break;
                    }
                };
                match &pool {
                    Some(p) => p.install(work),
                    None => work(),
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let results = unit::load_all(out, config, &methods);
    write_reports(out, &results)?;
    let line = serde_json::json!({
        "started_unix_ms": started_unix_ms,
        "wall_seconds": started.elapsed().as_secs_f64(),
        "jobs": jobs,
        "units_computed": computed.into_inner(),
        "units_total": results.len(),
    });
    append_line(&out.join("wall_time.jsonl"), &line.to_string())?;
    Ok(results)
}

fn run_group(
    out: &Path,
    config: &ExperimentConfig,
    task: TaskKind,
    seed: usize,
    methods: &[Method],
    computed: &std::sync::atomic::AtomicUsize,
    log: &(dyn Fn(&str) + Sync),
) -> Result<()> {
    for &method in methods {
        let path = unit::unit_path(out, task, seed, method);
        let tag = format!("{task} seed {seed} {}", method.name());
        if unit::load(&path).is_some() {
            log(&format!("{tag}: done earlier"));
            continue;
        }
        log(&format!("{tag}: running"));
        let r = unit::run_unit(out, config, task, seed, method, &mut |l| log(&format!("{tag}: {}", l.trim())))?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        crate::data::write_json(&path, &r)?;
        computed.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        log(&format!("{tag}: {}", r.summary()));
    }
    Ok(())
}

/// Appends one line to a log file (created when missing).
fn append_line(path: &Path, line: &str) -> Result<()> {
    use std::io::Write as _;
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| Error::io(path, e))?;
    writeln!(f, "{line}").map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_second_experiment_on_the_same_folder_is_refused() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let first = super::lock_folder(dir.path()).unwrap_or_else(|e| panic!("{e}"));
        let err = super::lock_folder(dir.path()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("another fpl experiment") && err.contains(&std::process::id().to_string()), "{err}");
        drop(first);
        assert!(super::lock_folder(dir.path()).is_ok(), "the lock goes with its holder");
    }
}
