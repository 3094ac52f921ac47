//! The unit list of an experiment (`plan.json`): one entry per (task, seed, method) with its id,
//! the inputs its result depends on and the shared stage folders it builds or reuses. Processes
//! that compute units (`fpl experiment run-unit`, on one machine or many) read it, check that
//! their own view of each unit's inputs (this binary's task settings) is the planned one, and
//! pick their units by index.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ExperimentConfig;
use crate::data::TaskKind;
use crate::methods::{Labels, Method};
use crate::{Error, Result};

/// `plan.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub config: ExperimentConfig,
    pub units: Vec<PlannedUnit>,
}

/// One unit of the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedUnit {
    /// `<task>/seed-<s>/<method>`, also the path of its result under `runs/`.
    pub id: String,
    pub task: TaskKind,
    pub seed: usize,
    pub method: Method,
    /// Everything its result depends on: the experiment's sizes and the policy settings this
    /// binary's task settings file gives with the experiment's overrides.
    pub inputs: serde_json::Value,
    /// The shared stage folders it builds or reuses, relative to the experiment folder.
    pub stages: Vec<String>,
}

/// The id of a unit.
pub fn unit_id(task: TaskKind, seed: usize, method: Method) -> String {
    format!("{}/seed-{seed}/{}", task.name(), method.name())
}

/// The stage folders (relative) a unit of `method` needs.
pub fn stages_of(task: TaskKind, seed: usize, method: Method) -> Vec<String> {
    let sd = format!("work/{}/seed-{seed}", task.name());
    let mut v = vec![format!("{sd}/demos")];
    match method {
        Method::Bc | Method::AdvantageConditioning => {}
        Method::FilteredBc => v.push(format!("{sd}/filtered")),
        m => v.push(match m.labels() {
            Labels::Single { match_comparisons: false } => format!("{sd}/single"),
            Labels::Single { match_comparisons: true } => format!("{sd}/single-k"),
            _ => format!("{sd}/multi"),
        }),
    }
    v
}

/// The plan of `config`. Units are listed method by method, and within a method (task, seed) by
/// (task, seed), so that shards taking every N-th unit start on different seeds' shared stages
/// instead of all waiting for the first seed's.
pub fn plan(config: &ExperimentConfig) -> Result<Plan> {
    let methods = config.validate()?;
    let mut units = Vec::new();
    for &method in &methods {
        for &task in &config.tasks {
            let settings = crate::methods::task_settings(task)?;
            let policy = config.policy_of(&settings, method);
            let (reward, eval) = (settings.reward, settings.eval);
            for seed in config.data_seeds() {
                let mut inputs = serde_json::json!({
                    "task": task.name(),
                    "seed": seed,
                    "method": method.name(),
                    "demos": config.demos_of(task),
                    "pairs": config.pairs_of(task),
                    "rollouts": config.rollouts,
                    "eval_episodes": config.eval_episodes,
                    "reward_epochs": config.reward_epochs,
                    // The motion history is gone; its empty list stays in the inputs so that
                    // folders planned before stay valid.
                    "history": [],
                    "policy": {
                        "steps": config.policy_steps.unwrap_or(policy.steps),
                        "batch": policy.batch,
                        "lr": policy.lr,
                        "cond_noise": policy.cond_noise,
                        "grip_timer": policy.grip_timer,
                        "clamp_inputs": policy.clamp_inputs,
                        // Checkpoint selection is gone; its 0 stays in the inputs so that
                        // folders planned before stay valid.
                        "select": 0,
                        "temperature": policy.temperature,
                    },
                });
                // Guidance when the task's file asks for it (folders planned before the field
                // stay valid).
                if policy.guidance.to_bits() != 1f32.to_bits() {
                    inputs["policy"]["guidance"] = serde_json::json!(policy.guidance);
                }
                // The reward settings are inputs of the methods that train a reward model.
                if method.labels() != crate::methods::Labels::None {
                    inputs["reward"] = serde_json::json!(reward);
                }
                // The target a conditioned policy is evaluated at, when the task's file names one
                // (folders planned before the [eval] table stay valid for tasks without it).
                if method.conditioned() && eval != crate::methods::EvalDefaults::default() {
                    inputs["eval"] = serde_json::json!(eval);
                }
                if task == TaskKind::ObjectRearrangement {
                    inputs["mix"] = serde_json::json!(config.mix);
                }
                units.push(PlannedUnit {
                    id: unit_id(task, seed, method),
                    task,
                    seed,
                    method,
                    inputs,
                    stages: stages_of(task, seed, method),
                });
            }
        }
    }
    Ok(Plan { config: config.clone(), units })
}

/// Where the plan of an experiment folder is.
pub fn plan_path(out: &Path) -> std::path::PathBuf {
    out.join("plan.json")
}

/// Writes the plan of `config` into `out` (a new folder, or one planned with the same settings:
/// then nothing changes); a folder with other settings is refused, naming them.
pub fn write(out: &Path, config: &ExperimentConfig) -> Result<Plan> {
    let p = plan(config)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    // Every pod of a Kubernetes Indexed Job may plan the same folder at once.
    let _held = super::lock::acquire(&out.join("plan.lock"), &mut |_| {})?;
    super::open_folder(out, config)?;
    let path = plan_path(out);
    if path.exists() {
        let saved = read(out)?;
        check_units(out, &saved, &p)?;
        return Ok(saved);
    }
    crate::data::write_json(&path, &p)?;
    Ok(p)
}

/// The plan saved in `out`.
pub fn read(out: &Path) -> Result<Plan> {
    let path = plan_path(out);
    if !path.exists() {
        return Err(Error::Experiment {
            out: out.to_path_buf(),
            problem: format!(
                "no plan.json; run `fpl experiment plan --out {}` (with the experiment's settings) first",
                out.display()
            ),
        });
    }
    crate::data::read_json(&path, "experiment plan")
}

/// Checks that every saved unit's inputs are the ones `now` computes (this binary's task
/// settings); the first unit that differs is refused with the inputs that changed.
pub fn check_units(out: &Path, saved: &Plan, now: &Plan) -> Result<()> {
    for (s, n) in saved.units.iter().zip(&now.units) {
        if s.id != n.id {
            return Err(Error::Experiment {
                out: out.to_path_buf(),
                problem: format!(
                    "plan.json lists unit {} where this fpl plans {}; the plan was written by another version",
                    s.id, n.id
                ),
            });
        }
        if s.inputs != n.inputs {
            let mut changed = Vec::new();
            diff_values("", &s.inputs, &n.inputs, "planned", &mut changed);
            return Err(Error::Experiment {
                out: out.to_path_buf(),
                problem: format!(
                    "unit {}: its inputs changed since it was planned: {}; plan a new --out, or run the fpl that planned it",
                    s.id,
                    changed.join(", ")
                ),
            });
        }
    }
    if saved.units.len() != now.units.len() {
        return Err(Error::Experiment {
            out: out.to_path_buf(),
            problem: format!("plan.json has {} units, this fpl plans {}", saved.units.len(), now.units.len()),
        });
    }
    Ok(())
}

/// The keys (dotted) whose values differ between `a` (then) and `b` (now), as
/// "key (<then> A, now B)".
pub(super) fn diff_values(
    prefix: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
    then: &str,
    out: &mut Vec<String>,
) {
    match (a.as_object(), b.as_object()) {
        (Some(x), Some(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let null = serde_json::Value::Null;
                let name = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                diff_values(&name, x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), then, out);
            }
        }
        _ if a != b => out.push(format!("{prefix} ({then} {a}, now {b})")),
        _ => {}
    }
}

/// The units of shard `k` of `n`: those whose index in the plan is `k` modulo `n`.
pub fn shard(plan: &Plan, k: usize, n: usize) -> Result<Vec<&PlannedUnit>> {
    if n == 0 || k >= n {
        return Err(Error::Usage(format!("--shard {k}/{n}: K must be in 0..N and N at least 1")));
    }
    Ok(plan.units.iter().enumerate().filter(|(i, _)| i % n == k).map(|(_, u)| u).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> ExperimentConfig {
        let mut c = ExperimentConfig::paper(vec![TaskKind::BimodalSquare, TaskKind::ObjectRearrangement], 3);
        c.methods = vec![Method::Bc, Method::Fpl, Method::FilteredBc];
        c
    }

    #[test]
    fn the_plan_lists_every_unit_once_with_its_stages_and_shards_cover_it() {
        let p = plan(&config()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.units.len(), 2 * 3 * 3);
        let ids: std::collections::BTreeSet<&str> = p.units.iter().map(|u| u.id.as_str()).collect();
        assert_eq!(ids.len(), p.units.len());
        let fpl = p.units.iter().find(|u| u.id == "object-rearrangement/seed-2/fpl").unwrap_or_else(|| panic!("fpl"));
        assert_eq!(fpl.stages, ["work/object-rearrangement/seed-2/demos", "work/object-rearrangement/seed-2/multi"]);
        assert_eq!(fpl.inputs["pairs"], 70);
        assert_eq!(fpl.inputs["policy"]["steps"], 12000);
        // The reward settings are inputs too: a changed settings file is not mixed into a resumed run.
        let reward =
            crate::methods::task_settings(TaskKind::ObjectRearrangement).unwrap_or_else(|e| panic!("{e}")).reward;
        assert_eq!(fpl.inputs["reward"]["ties"], reward.ties);
        assert_eq!(fpl.inputs["reward"]["keep_last"], reward.keep_last);
        let bc = p.units.iter().find(|u| u.id == "object-rearrangement/seed-2/bc").unwrap_or_else(|| panic!("bc"));
        assert!(bc.inputs.get("reward").is_none(), "BC trains no reward model");
        // Bimodal Square's file names its evaluation target: an input of its conditioned units
        // only; Object Rearrangement keeps the default deciles and so plans as before.
        let eval = crate::methods::task_settings(TaskKind::BimodalSquare).unwrap_or_else(|e| panic!("{e}")).eval;
        let sq = |m: &str| p.units.iter().find(|u| u.id == format!("bimodal-square/seed-0/{m}")).map(|u| &u.inputs);
        assert_eq!(sq("fpl").map(|i| i["eval"].clone()), Some(serde_json::json!(eval)));
        assert!(sq("bc").is_some_and(|i| i.get("eval").is_none()), "BC is not conditioned");
        assert!(fpl.inputs.get("eval").is_none(), "Object Rearrangement has no [eval] table");
        // The first units of four shards are four different seeds' (method-major order).
        let firsts: Vec<(TaskKind, usize)> =
            (0..4).map(|k| shard(&p, k, 4).map(|s| (s[0].task, s[0].seed))).collect::<Result<_>>().unwrap_or_default();
        assert_eq!(firsts.iter().collect::<std::collections::BTreeSet<_>>().len(), 4, "{firsts:?}");
        let mut all: Vec<&str> =
            (0..5).flat_map(|k| shard(&p, k, 5).unwrap_or_default()).map(|u| u.id.as_str()).collect();
        all.sort_unstable();
        assert_eq!(all, ids.into_iter().collect::<Vec<_>>());
        assert!(shard(&p, 3, 3).is_err() && shard(&p, 0, 0).is_err());
    }

    #[test]
    fn processes_planning_one_folder_at_once_all_succeed() {
        // As the pods of a Kubernetes Indexed Job do (each plans, then computes its shard).
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let out = dir.path().join("exp");
        let c = config();
        let results: Vec<Result<Plan>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..6).map(|_| s.spawn(|| write(&out, &c))).collect();
            handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(Error::Internal("panicked")))).collect()
        });
        for r in results {
            assert_eq!(r.unwrap_or_else(|e| panic!("{e}")).units.len(), 18);
        }
    }

    #[test]
    fn changed_inputs_are_refused_naming_the_unit_and_the_setting() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let c = config();
        write(dir.path(), &c).unwrap_or_else(|e| panic!("{e}"));
        write(dir.path(), &c).unwrap_or_else(|e| panic!("the same settings again: {e}"));
        // As if the plan had come from an fpl whose Bimodal Square settings train 6000 steps.
        let mut saved = read(dir.path()).unwrap_or_else(|e| panic!("{e}"));
        saved.units[1].inputs["policy"]["steps"] = 6000.into();
        crate::data::write_json(&plan_path(dir.path()), &saved).unwrap_or_else(|e| panic!("{e}"));
        let err = write(dir.path(), &c).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(
            err.contains(&format!("unit {}", saved.units[1].id))
                && err.contains("policy.steps (planned 6000, now 12000)"),
            "{err}"
        );
    }
}
