//! `fpl experiment`: every method from scratch per seed (demos, labels, reward, policy,
//! evaluation on held-out seeds), the paper's simulation table (section 5, Tables 2, 5, 6).
//!
//! Layout of the output folder:
//! - `config.json`: the settings; a rerun with other settings is refused (never mixed).
//! - `work/<task>/seed-<s>/`: the projects of a seed (`demos`, `multi`, `single`, `single-k`,
//!   `filtered`), each finished with a stamp (see [`prepare`]).
//! - `runs/<task>/seed-<s>/<method>.json`: one finished (task, seed, method) unit. A killed run
//!   restarts at the first unit without its file; half-built folders are rebuilt.
//! - `plan.json`: the unit list (`plan`): ids, inputs, the stage folders each needs.
//! - `units.jsonl`, `stages.jsonl`: one line per unit computed (host, pid, wall and CPU seconds,
//!   peak memory) and per stage folder built; `*.lock` beside each stage folder and unit file.
//! - `results.csv`, `results.json`, `table.md`: written from every finished unit.

pub mod cost;
pub mod lock;
pub mod plan;
mod prepare;
mod report;
pub mod tune;
mod unit;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use plan::{Plan, PlannedUnit};
pub use prepare::{StageStamp, confirm_axes};
pub use report::{Row, correlation, mean_se, rows, table_markdown, write_reports};
pub use unit::{EpisodeSummary, EvalResult, UnitResult};

use crate::data::{Split, TaskKind};
use crate::methods::{Method, PolicyKnobs};
use crate::sim::expert::DemoMix;
use crate::{Error, Result};

/// The settings of an experiment (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentConfig {
    pub tasks: Vec<TaskKind>,
    pub seeds: usize,
    pub methods: Vec<Method>,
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
    /// Object Rearrangement's demo mix (the paper's: handling; configs saved before the field
    /// read as the placed mix they were run with).
    #[serde(default)]
    pub mix: DemoMix,
    /// Which data seeds the run uses: seed i is `split.seed(i)` (configs saved before the field
    /// ran on seeds 0, 1, ...: dev).
    #[serde(default)]
    pub split: Split,
    /// Policy knobs set for every method over the task's settings file (a tuning grid's point);
    /// empty in a reported run, where each method has its file's own values.
    #[serde(default, skip_serializing_if = "PolicyKnobs::is_empty")]
    pub knobs: PolicyKnobs,
}

impl ExperimentConfig {
    /// The paper's sizes for `tasks`, every method, `seeds` seeds.
    pub fn paper(tasks: Vec<TaskKind>, seeds: usize) -> Self {
        Self {
            tasks,
            seeds,
            methods: Method::TABLE.to_vec(),
            demos: None,
            pairs: None,
            rollouts: 100,
            eval_episodes: 50,
            policy_steps: None,
            reward_epochs: 50,
            mix: DemoMix::Handling,
            split: Split::Dev,
            knobs: PolicyKnobs::default(),
        }
    }

    /// The policy settings `method` trains and samples with under the task's `settings`: the
    /// file's `[policy]` table, the method's own table in it, then this run's knobs.
    pub fn policy_of(&self, settings: &crate::methods::TaskSettings, method: Method) -> crate::methods::PolicyDefaults {
        self.knobs.apply(settings.policy_of(method))
    }

    /// The data seeds of the run, in order: `seeds` seeds from the start of its split.
    pub fn data_seeds(&self) -> Vec<usize> {
        (0..self.seeds).map(|i| self.split.seed(i) as usize).collect()
    }

    /// Checks the settings; errors say which one is wrong.
    pub fn validate(&self) -> Result<Vec<Method>> {
        if self.seeds == 0 {
            return Err(Error::Usage("--seeds must be at least 1".into()));
        }
        let room = self.split.range().end - self.split.range().start;
        if self.seeds as u64 > room {
            return Err(Error::Usage(format!("--seeds {}: the {} split has {room} seeds", self.seeds, self.split)));
        }
        if self.tasks.is_empty() {
            return Err(Error::Usage("no task to run".into()));
        }
        if let Some(t) = self.tasks.iter().find(|t| **t == TaskKind::BimodalSquareInverted) {
            return Err(Error::Usage(format!(
                "task {t}: the inverted evaluation is part of bimodal-square; run that task"
            )));
        }
        if self.eval_episodes == 0 || self.policy_steps == Some(0) {
            return Err(Error::Usage("--eval-episodes and --policy-steps must be at least 1".into()));
        }
        if self.demos.is_some_and(|d| d < 2) || self.pairs == Some(0) {
            return Err(Error::Usage("--demos must be at least 2 and --pairs at least 1".into()));
        }
        self.knobs.check().map_err(|e| Error::Usage(format!("knobs: {e}")))?;
        if self.methods.is_empty() {
            return Err(Error::Usage("no method to run".into()));
        }
        if let Some(m) = self.methods.iter().find(|m| !Method::TABLE.contains(m)) {
            return Err(Error::Usage(format!(
                "method {m} is not one of the table's ({})",
                Method::TABLE.map(Method::name).join(", ")
            )));
        }
        Ok(self.methods.clone())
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

/// The settings that differ between `saved` and `now`, as "name (saved X, now Y)".
pub fn settings_diff(saved: &ExperimentConfig, now: &ExperimentConfig) -> Vec<String> {
    let (a, b) = (serde_json::to_value(saved).unwrap_or_default(), serde_json::to_value(now).unwrap_or_default());
    let mut out = Vec::new();
    plan::diff_values("", &a, &b, "saved", &mut out);
    out
}

/// Saves `config` into a new folder, or checks it against the one saved there.
pub fn open_folder(out: &Path, config: &ExperimentConfig) -> Result<()> {
    let path = config_path(out);
    if path.exists() {
        let saved: ExperimentConfig = crate::data::read_json(&path, "experiment config")?;
        if saved != *config {
            return Err(Error::Experiment {
                out: out.to_path_buf(),
                problem: format!(
                    "holds an experiment with other settings: {}; use another --out or the same settings",
                    settings_diff(&saved, config).join(", ")
                ),
            });
        }
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::data::write_json(&path, config)
}

/// Runs every unfinished (task, seed, method) unit, then writes the reports. The (task, seed)
/// groups are shared out over `jobs` threads (a group's shared stages stay on one thread); a job
/// with no group left helps the running ones unit by unit.
/// Other processes may work on the same folder at the same time (`fpl experiment run-unit`, a
/// second `fpl experiment`): stages and units are locked, none is computed twice.
/// `log` gets one line per step.
pub fn run(out: &Path, config: &ExperimentConfig, jobs: usize, log: &(dyn Fn(&str) + Sync)) -> Result<Vec<UnitResult>> {
    let plan = plan::write(out, config)?;
    let started = std::time::Instant::now();
    let started_unix_ms = crate::data::now_unix_ms();
    let computed = std::sync::atomic::AtomicUsize::new(0);
    let groups: Vec<(TaskKind, usize)> =
        config.tasks.iter().flat_map(|&t| config.data_seeds().into_iter().map(move |s| (t, s))).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failure: std::sync::Mutex<Option<Error>> = std::sync::Mutex::new(None);
    // More jobs than groups still help: the extra ones take units of the running groups.
    let jobs = jobs.clamp(1, plan.units.len().max(1));
    let (next, failure_ref, computed_ref, groups_ref, plan_ref) = (&next, &failure, &computed, &groups, &plan);
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(move || {
                let failed = || failure_ref.lock().is_ok_and(|f| f.is_some());
                let run = |units: &[&PlannedUnit]| match run_units(out, &plan_ref.config, units, jobs == 1, log) {
                    Ok(n) => {
                        computed_ref.fetch_add(n, std::sync::atomic::Ordering::SeqCst);
                        true
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure_ref.lock() {
                            f.get_or_insert(e);
                        }
                        false
                    }
                };
                let work = || {
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        let Some(&(task, seed)) = groups_ref.get(i) else { break };
                        let units: Vec<&PlannedUnit> =
                            plan_ref.units.iter().filter(|u| u.task == task && u.seed == seed).collect();
                        if failed() || !run(&units) {
                            return;
                        }
                    }
                    // No group left: help the groups still running, from their last unit backwards
                    // (the owners go forwards), skipping what another job holds. Without this a
                    // run of 3 seeds on 2 jobs computes its third seed on one core.
                    if jobs > 1 && !failed() {
                        let missing = collect(out, plan_ref).1;
                        let rest: Vec<&PlannedUnit> =
                            plan_ref.units.iter().rev().filter(|u| missing.contains(&u.id)).collect();
                        run(&rest);
                    }
                };
                on_own_thread(jobs, work);
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let (results, _) = collect(out, &plan);
    let line = serde_json::json!({
        "started_unix_ms": started_unix_ms,
        "wall_seconds": started.elapsed().as_secs_f64(),
        "jobs": jobs,
        "units_computed": computed.into_inner(),
        "units_total": results.len(),
    });
    write_all_reports(out, &results, Some(&line))?;
    Ok(results)
}

/// Runs `work` on a one-thread pool of its own when `jobs` run at once: each job's candle work (its
/// parallel maps, and its matrix products when RAYON_NUM_THREADS=1, as `fpl experiment` sets it)
/// stays on its thread instead of queueing in the global pool that all jobs share.
pub(crate) fn on_own_thread<R: Send>(jobs: usize, work: impl FnOnce() -> R + Send) -> R {
    match (jobs > 1).then(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok()).flatten() {
        Some(pool) => pool.install(work),
        None => work(),
    }
}

/// Writes the reports and appends `line` (if any) to `wall_time.jsonl`, under the folder's
/// report lock (two processes finishing at once take turns).
fn write_all_reports(out: &Path, results: &[UnitResult], line: Option<&serde_json::Value>) -> Result<()> {
    let _held = lock::acquire(&out.join("reports.lock"), &mut |_| {})?;
    write_reports(out, results)?;
    line.map_or(Ok(()), |l| lock::append_line(&out.join("wall_time.jsonl"), &l.to_string()))
}

/// The finished units of `plan` in table order, and the ids of the missing ones.
pub fn collect(out: &Path, plan: &Plan) -> (Vec<UnitResult>, Vec<String>) {
    let mut results = Vec::new();
    let mut missing = Vec::new();
    let methods: Vec<Method> = plan.config.validate().unwrap_or_default();
    for &task in &plan.config.tasks {
        for &m in &methods {
            for seed in plan.config.data_seeds() {
                match unit::load(&unit::unit_path(out, task, seed, m)) {
                    Some(r) => results.push(r),
                    None => missing.push(plan::unit_id(task, seed, m)),
                }
            }
        }
    }
    (results, missing)
}

/// Computes those of `units` that are neither finished nor being computed by someone else, in
/// order; a unit another process holds is come back to at the end (by then usually finished).
/// A unit that fails is logged and the others are still computed; the call then fails naming
/// every failed unit. `exclusive`: this process computes nothing else meanwhile, so each unit's
/// CPU time and peak memory are its own (`units.jsonl`). Returns how many units it computed.
pub fn run_units(
    out: &Path,
    config: &ExperimentConfig,
    units: &[&PlannedUnit],
    exclusive: bool,
    log: &(dyn Fn(&str) + Sync),
) -> Result<usize> {
    let mut computed = 0;
    let mut failed: Vec<(String, Error)> = Vec::new();
    // First pass without waiting; the second waits for the units others held.
    let mut pending = units.to_vec();
    for wait in [false, true] {
        let mut busy = Vec::new();
        for u in pending {
            match compute(out, config, u, wait, exclusive, log) {
                Ok(Outcome::Busy) => busy.push(u),
                Ok(Outcome::Computed) => computed += 1,
                Ok(Outcome::Done) => {}
                Err(e) => {
                    log(&format!("{}: FAILED: {e}", u.id));
                    failed.push((u.id.clone(), e));
                }
            }
        }
        pending = busy;
    }
    match failed.len() {
        0 => Ok(computed),
        1 => Err(failed.remove(0).1),
        n => Err(Error::Invalid(format!(
            "{n} units failed: {}",
            failed.iter().map(|(id, e)| format!("{id}: {e}")).collect::<Vec<_>>().join("; ")
        ))),
    }
}

#[derive(Debug, PartialEq)]
enum Outcome {
    Done,
    Busy,
    Computed,
}

fn compute(
    out: &Path,
    config: &ExperimentConfig,
    u: &PlannedUnit,
    wait: bool,
    exclusive: bool,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Outcome> {
    let method = u.method;
    let path = unit::unit_path(out, u.task, u.seed, method);
    let tag = format!("{} seed {} {}", u.task, u.seed, u.method);
    if unit::load(&path).is_some() {
        log(&format!("{tag}: done earlier"));
        return Ok(Outcome::Done);
    }
    let lock_path = path.with_extension("lock");
    let held = if wait {
        Some(lock::acquire(&lock_path, &mut |h| log(&format!("{tag}: waiting for {h}, who computes it")))?)
    } else {
        lock::try_acquire(&lock_path)?
    };
    let Some(_held) = held else {
        log(&format!("{tag}: being computed by {}; coming back to it", lock::holder(&lock_path)));
        return Ok(Outcome::Busy);
    };
    if unit::load(&path).is_some() {
        log(&format!("{tag}: done by another process"));
        return Ok(Outcome::Done);
    }
    log(&format!("{tag}: running"));
    let started_unix_ms = crate::data::now_unix_ms();
    let meter = cost::Meter::start(exclusive);
    let r = unit::run_unit(out, config, u.task, u.seed, method, &mut |l| log(&format!("{tag}: {}", l.trim())))?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    crate::data::write_json(&path, &r)?;
    let c = meter.finish();
    let line = serde_json::json!({
        "unit": u.id,
        "host": lock::host(),
        "pid": std::process::id(),
        "started_unix_ms": started_unix_ms,
        "wall_seconds": c.wall_seconds,
        "cpu_seconds": c.cpu_seconds,
        "peak_rss_mib": c.peak_rss_mib,
    });
    lock::append_line(&out.join("units.jsonl"), &line.to_string())?;
    log(&format!("{tag}: {}", r.summary()));
    Ok(Outcome::Computed)
}

/// Where one planned unit is.
#[derive(Clone, Debug, PartialEq)]
pub enum UnitState {
    /// Finished; `units.jsonl`'s line for it, when it has one (host, pid, wall seconds).
    Done(Option<serde_json::Value>),
    /// Its lock is held: being computed by this holder ("host pid").
    Running(String),
    /// Not started, or started by a process that has ended (it restarts from finished stages).
    Todo,
}

/// What `status` found.
pub struct Status {
    /// Every planned unit, in plan order.
    pub units: Vec<(PlannedUnit, UnitState)>,
    /// Stage folders (relative) being built now, with their holders.
    pub building: Vec<(String, String)>,
}

/// Every planned unit of `out` with its state, and the stage folders being built now.
pub fn status(out: &Path) -> Result<Status> {
    let plan = plan::read(out)?;
    let lines = units_log(out)?;
    let mut units = Vec::new();
    let mut building = std::collections::BTreeMap::new();
    for u in plan.units {
        let path = unit::unit_path(out, u.task, u.seed, u.method);
        let state = if unit::load(&path).is_some() {
            UnitState::Done(lines.iter().rev().find(|l| l["unit"] == u.id.as_str()).cloned())
        } else if let Some(h) = lock::held_by(&path.with_extension("lock"))? {
            UnitState::Running(h)
        } else {
            UnitState::Todo
        };
        let mut stage_dirs: Vec<PathBuf> = u.stages.iter().map(|s| out.join(s)).collect();
        if let Some(demos) = u.stages.first() {
            stage_dirs.push(out.join(demos).join("policies").join(Method::Bc.name()));
        }
        for dir in stage_dirs {
            let rel = dir.strip_prefix(out).unwrap_or(&dir).to_string_lossy().into_owned();
            if let std::collections::btree_map::Entry::Vacant(e) = building.entry(rel)
                && let Some(h) = lock::held_by(&lock::lock_path_of(&dir))?
            {
                e.insert(h);
            }
        }
        units.push((u, state));
    }
    Ok(Status { units, building: building.into_iter().collect() })
}

/// The lines of `out/units.jsonl` (none when it does not exist yet; a torn last line is skipped).
fn units_log(out: &Path) -> Result<Vec<serde_json::Value>> {
    let path = out.join("units.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(Error::io(&path, e)),
    };
    Ok(text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect())
}

/// What `merge` found.
pub struct Merged {
    pub results: Vec<UnitResult>,
    /// Ids of the planned units without a result.
    pub missing: Vec<String>,
}

/// Writes the reports of every finished unit of the folder's plan (as the single-machine run
/// does) and, once no unit is missing, one `wall_time.jsonl` line over the units (`units.jsonl`): from
/// the first unit's start to the last one's end, the summed unit seconds (job-seconds) and the
/// processes that computed them.
pub fn merge(out: &Path) -> Result<Merged> {
    let plan = plan::read(out)?;
    plan::check_units(out, &plan, &plan::plan(&plan.config)?)?;
    let (results, missing) = collect(out, &plan);
    let lines = units_log(out)?;
    let start = lines.iter().filter_map(|l| l["started_unix_ms"].as_f64()).fold(f64::INFINITY, f64::min);
    let end = lines
        .iter()
        .filter_map(|l| Some(l["started_unix_ms"].as_f64()? + 1000.0 * l["wall_seconds"].as_f64()?))
        .fold(f64::NEG_INFINITY, f64::max);
    let processes: std::collections::BTreeSet<String> =
        lines.iter().map(|l| format!("{}:{}", l["host"].as_str().unwrap_or("?"), l["pid"])).collect();
    let line = serde_json::json!({
        "merged": true,
        "started_unix_ms": if start.is_finite() { start } else { 0.0 },
        "wall_seconds": if end > start { (end - start) / 1000.0 } else { 0.0 },
        "job_seconds": lines.iter().filter_map(|l| l["wall_seconds"].as_f64()).sum::<f64>(),
        "processes": processes.len(),
        "units_computed": lines.len(),
        "units_total": plan.units.len(),
        "units_missing": missing.len(),
    });
    // A partial table gets no wall-time line: a merge retried until the run is complete (the
    // Kubernetes merge Job) adds one line, at the end.
    write_all_reports(out, &results, missing.is_empty().then_some(&line))?;
    Ok(Merged { results, missing })
}
