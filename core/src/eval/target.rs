//! The target a conditioned policy is asked for: its task's `[eval]` rules
//! (`methods::task_settings`) over the conditioning it was trained on. The experiment's
//! evaluations, `fpl eval --auto-target`, the Steer view's "Auto" sliders and `fpl loop`'s
//! rollouts all ask through here, so each asks what the results were made with.

use crate::Result;
use crate::data::{EpisodeMeta, TaskKind};
use crate::methods::{self, Ask};
use crate::policy::{Recipe, Target};

/// `task`'s target for a policy with `n_axes` axes conditioned on `rows` (every conditioning
/// row: one per episode, or one per step); `scores` is one row per episode of `metas`, from which
/// the peg axis is found ([`peg_axis_of`]).
pub fn task_target(
    task: TaskKind,
    metas: &[&EpisodeMeta],
    scores: &[Vec<f32>],
    rows: &[Vec<f32>],
    n_axes: usize,
    ask: Ask,
) -> Result<Target> {
    let rules = methods::task_settings(task)?.eval;
    Ok(methods::eval_target(rows, n_axes, ask, peg_axis_of(metas, scores), &rules))
}

/// [`task_target`] of a recipe's conditioning.
pub fn recipe_target(recipe: &Recipe, task: TaskKind, ask: Ask) -> Result<Target> {
    let metas: Vec<&EpisodeMeta> = recipe.episodes.iter().map(|e| &e.meta).collect();
    let scores: Vec<Vec<f32>> = recipe.cond.iter().map(|c| c.per_step.first().cloned().unwrap_or_default()).collect();
    let rows: Vec<Vec<f32>> = recipe.cond.iter().flat_map(|c| c.per_step.iter().cloned()).collect();
    task_target(task, &metas, &scores, &rows, recipe.axes.len(), ask)
}

/// The axis of a Bimodal Square conditioning that measures "right peg": of the episodes
/// `metas` and their conditioning `scores` (one row per episode), the axis whose values
/// correlate most with the true peg. None for another task or fewer than two axes.
pub fn peg_axis_of(metas: &[&EpisodeMeta], scores: &[Vec<f32>]) -> Option<usize> {
    let k = scores.first().map_or(0, Vec::len);
    if k < 2 || metas.first().is_none_or(|m| m.task.data_task() != TaskKind::BimodalSquare) {
        return None;
    }
    let peg: Vec<f64> = metas.iter().map(|m| crate::oracle::axis_values(m)[1]).collect();
    (0..k)
        .map(|a| {
            let z: Vec<f64> = scores.iter().map(|r| r.get(a).map_or(0.0, |&v| f64::from(v))).collect();
            (a, super::experiment::correlation(&z, &peg))
        })
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(a, _)| a)
}
