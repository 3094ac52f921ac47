//! `fpl experiment tune`: every method tuned alike. One grid of the policy knobs the task's file
//! sets (grip timer, clamped inputs, temperature, guidance), one budget, the dev seeds only; each
//! method gets the grid point with its best dev mean, written as `[method.<name>]` tables.
//!
//! The knobs that change training (grip timer, clamped inputs) get one experiment folder per
//! combination (`<out>/train-<k>/`, an ordinary experiment run with those knobs for every method,
//! at the grid's first sampling point); the sampling knobs (temperature, guidance) re-evaluate the
//! policies saved there (`<out>/train-<k>/points/<point>/<task>/seed-<s>/<method>.json`), so a
//! sampling point costs evaluations, not training. Guidance does not apply to an unconditioned
//! method (its guided and plain samples are the same): such a method is scored at the grid's first
//! guidance only. The score is Bimodal Square's mean throughput over the normal and inverted
//! evaluations, Object Rearrangement's strict success; ties go to the earlier grid point.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{ExperimentConfig, UnitResult, mean_se, plan, unit};
use crate::data::{Split, TaskKind};
use crate::methods::{Method, PolicyKnobs};
use crate::policy::Target;
use crate::{Error, Result};

/// A grid file: the values to try per knob (an empty or absent list: the task file's value).
/// The training knobs are either crossed (`grip_timer` x `clamp_inputs`) or listed as whole
/// combinations in `train` (e.g. `train = [{ grip_timer = true, clamp_inputs = true },
/// { grip_timer = false, clamp_inputs = false }]`), never both.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    #[serde(default)]
    pub train: Vec<PolicyKnobs>,
    #[serde(default)]
    pub grip_timer: Vec<bool>,
    #[serde(default)]
    pub clamp_inputs: Vec<bool>,
    #[serde(default)]
    pub temperature: Vec<f32>,
    #[serde(default)]
    pub guidance: Vec<f32>,
}

/// A grid point's training knobs and its sampling knobs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    /// Index of the training folder (`train-<k>`).
    pub train: usize,
    pub knobs: PolicyKnobs,
}

impl Point {
    /// "grip_timer=true clamp_inputs=false temperature=1.25 guidance=1.5" (set knobs only).
    pub fn label(&self) -> String {
        knob_label(&self.knobs)
    }

    /// The sampling part as a folder name ("t1.25-g1.5").
    fn sampling_dir(&self) -> String {
        let f = |v: Option<f32>| v.map_or("file".to_owned(), |x| format!("{x}"));
        format!("t{}-g{}", f(self.knobs.temperature), f(self.knobs.guidance))
    }
}

fn knob_label(k: &PolicyKnobs) -> String {
    let mut parts = Vec::new();
    if let Some(v) = k.grip_timer {
        parts.push(format!("grip_timer={v}"));
    }
    if let Some(v) = k.clamp_inputs {
        parts.push(format!("clamp_inputs={v}"));
    }
    if let Some(v) = k.temperature {
        parts.push(format!("temperature={v}"));
    }
    if let Some(v) = k.guidance {
        parts.push(format!("guidance={v}"));
    }
    if parts.is_empty() { "the task file's values".to_owned() } else { parts.join(" ") }
}

fn options<T: Copy>(v: &[T]) -> Vec<Option<T>> {
    if v.is_empty() { vec![None] } else { v.iter().copied().map(Some).collect() }
}

impl Grid {
    /// Reads a grid file; the error names the file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let g: Self = toml::from_str(&text).map_err(|e| Error::bad_file(path, e.to_string()))?;
        for t in &g.temperature {
            crate::policy::check_temperature(*t).map_err(|e| Error::bad_file(path, format!("temperature: {e}")))?;
        }
        for w in &g.guidance {
            crate::policy::check_guidance(*w).map_err(|e| Error::bad_file(path, format!("guidance: {e}")))?;
        }
        let crossed = !g.grip_timer.is_empty() || !g.clamp_inputs.is_empty();
        if !g.train.is_empty() && crossed {
            return Err(Error::bad_file(path, "give the training knobs as `train` or as lists, not both"));
        }
        if g.train.iter().any(|t| t.temperature.is_some() || t.guidance.is_some()) {
            return Err(Error::bad_file(
                path,
                "`train` sets grip_timer and clamp_inputs only (sampling knobs are lists)",
            ));
        }
        Ok(g)
    }

    /// The training knobs' combinations, in grid order.
    pub fn training(&self) -> Vec<PolicyKnobs> {
        if !self.train.is_empty() {
            return self.train.clone();
        }
        let mut out = Vec::new();
        for grip_timer in options(&self.grip_timer) {
            for clamp_inputs in options(&self.clamp_inputs) {
                out.push(PolicyKnobs { grip_timer, clamp_inputs, ..PolicyKnobs::default() });
            }
        }
        out
    }

    /// Every grid point, training-major.
    pub fn points(&self) -> Vec<Point> {
        let mut out = Vec::new();
        for (k, t) in self.training().into_iter().enumerate() {
            for temperature in options(&self.temperature) {
                for guidance in options(&self.guidance) {
                    out.push(Point { train: k, knobs: PolicyKnobs { temperature, guidance, ..t.clone() } });
                }
            }
        }
        out
    }

    /// The first sampling point: the one the training folders' own units are evaluated at.
    fn first_sampling(&self) -> PolicyKnobs {
        PolicyKnobs {
            temperature: self.temperature.first().copied(),
            guidance: self.guidance.first().copied(),
            ..PolicyKnobs::default()
        }
    }

    /// Whether `p` samples at [`Self::first_sampling`].
    fn at_first_sampling(&self, p: &Point) -> bool {
        let f = self.first_sampling();
        (p.knobs.temperature, p.knobs.guidance) == (f.temperature, f.guidance)
    }

    /// Whether `p` is scored for `method`: an unconditioned method only at the first guidance.
    pub fn applies(&self, p: &Point, method: Method) -> bool {
        method.conditioned() || p.knobs.guidance == self.guidance.first().copied()
    }
}

/// One method's score at one grid point: per seed, then mean and standard error.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Cell {
    pub task: TaskKind,
    pub method: Method,
    pub point: String,
    pub knobs: PolicyKnobs,
    pub per_seed: Vec<f64>,
    pub mean: f64,
    pub se: f64,
    /// The method's choice on this task.
    pub chosen: bool,
}

/// What a tuning run found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tuned {
    pub cells: Vec<Cell>,
    /// Per (task, method): the chosen knobs.
    pub chosen: Vec<(TaskKind, String, PolicyKnobs)>,
}

/// The score a unit's evaluations give (see the module doc).
pub fn score(task: TaskKind, evals: &[super::EvalResult]) -> f64 {
    if task == TaskKind::ObjectRearrangement {
        evals.iter().find(|e| e.name == "normal").map_or(0.0, |e| e.metrics.strict)
    } else {
        let v: Vec<f64> = evals.iter().map(|e| e.metrics.throughput).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }
}

/// Runs the tuning in `out`: `base` is the budget (seeds, sizes, methods, tasks) on the dev
/// split; `grid` the knobs. Writes `grid.md`, `grid.json` and `chosen.toml` into `out`.
pub fn run(
    out: &Path,
    base: &ExperimentConfig,
    grid: &Grid,
    jobs: usize,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Tuned> {
    if base.split != Split::Dev {
        return Err(Error::Invalid(format!(
            "tuning runs on the dev split only (asked: {}); test seeds are for the reported table",
            base.split
        )));
    }
    if !base.knobs.is_empty() {
        return Err(Error::Usage("tuning sets the knobs itself: give the budget only".into()));
    }
    let methods = base.validate()?;
    open_grid(out, grid)?;
    let first_sampling = grid.first_sampling();
    let mut units: Vec<Vec<UnitResult>> = Vec::new();
    for (k, t) in grid.training().iter().enumerate() {
        let config = ExperimentConfig { knobs: first_sampling.over(t), ..base.clone() };
        let dir = train_dir(out, k);
        log(&format!("training point {k} ({}) in {}", knob_label(t), dir.display()));
        units.push(super::run(&dir, &config, jobs, log)?);
    }
    let points = grid.points();
    // The units to evaluate again at each later sampling point.
    let mut todo: Vec<(&Point, &UnitResult)> = Vec::new();
    for p in &points {
        if grid.at_first_sampling(p) {
            continue;
        }
        for u in &units[p.train] {
            if grid.applies(p, u.method) {
                todo.push((p, u));
            }
        }
    }
    log(&format!("{} evaluations at the other sampling points", todo.len()));
    evaluate_points(out, base, &todo, jobs, log)?;
    let tuned = collect(out, base, grid, &methods, &units)?;
    write_reports(out, &tuned)?;
    Ok(tuned)
}

/// The folder of training point `k`.
pub fn train_dir(out: &Path, k: usize) -> PathBuf {
    out.join(format!("train-{k}"))
}

fn point_path(out: &Path, p: &Point, u: &UnitResult) -> PathBuf {
    train_dir(out, p.train)
        .join("points")
        .join(p.sampling_dir())
        .join(u.task.name())
        .join(format!("seed-{}", u.seed))
        .join(format!("{}.json", u.method))
}

/// Saves the grid into a new folder, or checks it is the one saved there.
fn open_grid(out: &Path, grid: &Grid) -> Result<()> {
    let path = out.join("grid.json");
    if path.exists() {
        let saved: Grid = crate::data::read_json(&path, "tuning grid")?;
        if saved != *grid {
            return Err(Error::Experiment {
                out: out.to_path_buf(),
                problem: "holds a tuning run over another grid; use another --out or the same grid".into(),
            });
        }
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::data::write_json(&path, grid)
}

/// Evaluates each (point, unit) whose file is missing, over `jobs` threads.
fn evaluate_points(
    out: &Path,
    base: &ExperimentConfig,
    todo: &[(&Point, &UnitResult)],
    jobs: usize,
    log: &(dyn Fn(&str) + Sync),
) -> Result<()> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let jobs = jobs.clamp(1, todo.len().max(1));
    let results: Vec<Result<()>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs)
            .map(|_| {
                let next = &next;
                s.spawn(move || {
                    let work = || -> Result<()> {
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            let Some(&(p, u)) = todo.get(i) else { return Ok(()) };
                            let path = point_path(out, p, u);
                            if path.exists() {
                                continue;
                            }
                            let evals = evaluate_point(out, base, p, u)?;
                            log(&format!(
                                "{} seed {} {} at {}: score {:.3}",
                                u.task,
                                u.seed,
                                u.method,
                                p.label(),
                                score(u.task, &evals)
                            ));
                            if let Some(dir) = path.parent() {
                                std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
                            }
                            crate::data::write_json(&path, &evals)?;
                        }
                    };
                    let pool =
                        (jobs > 1).then(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok()).flatten();
                    match &pool {
                        Some(p) => p.install(work),
                        None => work(),
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(Error::Internal("a tuning thread panicked"))))
            .collect()
    });
    results.into_iter().collect()
}

/// The unit's saved policy at the point's sampling knobs, evaluated on the unit's seeds and at
/// its targets.
fn evaluate_point(out: &Path, base: &ExperimentConfig, p: &Point, u: &UnitResult) -> Result<Vec<super::EvalResult>> {
    let method = u.method;
    let dir = train_dir(out, p.train);
    let stages = plan::stages_of(u.task, u.seed, method);
    let project = stages.last().map(|s| dir.join(s)).ok_or_else(|| Error::Internal("a unit without stages"))?;
    let mut policy = crate::policy::folder::load(&project, method.name())?;
    if let Some(t) = p.knobs.temperature {
        policy.config.temperature = t;
    }
    if let Some(g) = p.knobs.guidance {
        policy.config.guidance = g;
    }
    u.evals
        .iter()
        .map(|e| {
            let target = Target { values: e.target.clone() };
            unit::eval_one(&policy, &u.policy_id, &e.name, e.task, &target, base, u.seed)
        })
        .collect()
}

fn collect(
    out: &Path,
    base: &ExperimentConfig,
    grid: &Grid,
    methods: &[Method],
    units: &[Vec<UnitResult>],
) -> Result<Tuned> {
    let mut cells = Vec::new();
    let mut chosen = Vec::new();
    for &task in &base.tasks {
        for &m in methods {
            let first = cells.len();
            for p in grid.points().into_iter().filter(|p| grid.applies(p, m)) {
                let mut per_seed = Vec::new();
                for u in units[p.train].iter().filter(|u| u.task == task && u.method == m) {
                    let evals = if grid.at_first_sampling(&p) {
                        u.evals.clone()
                    } else {
                        crate::data::read_json(&point_path(out, &p, u), "tuning evaluation")?
                    };
                    per_seed.push(score(task, &evals));
                }
                let (mean, se) = mean_se(&per_seed).unwrap_or((0.0, 0.0));
                let (point, mut knobs) = (p.label(), p.knobs);
                if !m.conditioned() {
                    knobs.guidance = None;
                }
                cells.push(Cell { task, method: m, point, knobs, per_seed, mean, se, chosen: false });
            }
            // The best mean; ties go to the earlier point.
            let mut best: Option<usize> = None;
            for i in first..cells.len() {
                if best.is_none_or(|b| cells[i].mean > cells[b].mean) {
                    best = Some(i);
                }
            }
            if let Some(b) = best {
                cells[b].chosen = true;
                chosen.push((task, m.name().to_owned(), cells[b].knobs.clone()));
            }
        }
    }
    Ok(Tuned { cells, chosen })
}

impl Tuned {
    /// The tasks that have a choice, in order.
    pub fn tasks(&self) -> Vec<TaskKind> {
        let mut tasks: Vec<TaskKind> = self.chosen.iter().map(|c| c.0).collect();
        tasks.dedup();
        tasks
    }
}

/// `chosen.toml`'s text for `task`: one `[method.<name>]` table per method.
pub fn chosen_toml(tuned: &Tuned, task: TaskKind) -> String {
    let mut s = format!(
        "# Chosen by `fpl experiment tune` on dev seeds for {task}: each method's grid point with the best dev mean\n\
         # (grid.md). Copy these tables into core/src/methods/task_settings/{task}.toml.\n"
    );
    for (t, m, knobs) in &tuned.chosen {
        if *t != task {
            continue;
        }
        let body = toml::to_string(knobs).unwrap_or_default();
        let _ = write!(s, "\n[method.{m}]\n{body}");
    }
    s
}

/// The whole grid as a Markdown table per task (mean +/- s.e. over the dev seeds; the chosen in bold).
pub fn grid_markdown(tuned: &Tuned) -> String {
    let mut s = String::new();
    let mut tasks: Vec<TaskKind> = tuned.cells.iter().map(|c| c.task).collect();
    tasks.dedup();
    for task in tasks {
        let metric =
            if task == TaskKind::ObjectRearrangement { "strict success" } else { "mean throughput (normal, inverted)" };
        let _ =
            write!(s, "\n{task}: {metric}, mean ± s.e. over the dev seeds (per seed in brackets); bold: chosen\n\n");
        s += "| Method | Grid point | Score | Per seed |\n|---|---|---|---|\n";
        for c in tuned.cells.iter().filter(|c| c.task == task) {
            let per: Vec<String> = c.per_seed.iter().map(|v| format!("{v:.3}")).collect();
            let score = format!("{:.3} ± {:.3}", c.mean, c.se);
            let score = if c.chosen { format!("**{score}**") } else { score };
            let _ = writeln!(s, "| {} | {} | {score} | {} |", c.method, c.point, per.join(", "));
        }
    }
    s
}

fn write_reports(out: &Path, tuned: &Tuned) -> Result<()> {
    crate::data::write_json(&out.join("tuned.json"), tuned)?;
    crate::data::write_atomic(&out.join("grid.md"), grid_markdown(tuned).as_bytes())?;
    for task in tuned.tasks() {
        crate::data::write_atomic(
            &out.join(format!("chosen-{}.toml", task.name())),
            chosen_toml(tuned, task).as_bytes(),
        )?;
    }
    Ok(())
}
