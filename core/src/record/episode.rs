//! A recorded episode in Rerun: scene, body transforms, action, targets, events and reward curves.

use std::collections::BTreeMap;

use crate::Result;
use crate::data::{Episode, SceneDesc};

use super::Recorder;

/// Per-axis reward curves g of one episode, with the episode step of each value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeRewards {
    pub axes: Vec<String>,
    /// `curves[axis][token]`.
    pub curves: Vec<Vec<f32>>,
    /// The episode step each token shows.
    pub steps: Vec<usize>,
}

/// The conditioning targets an episode ran with, per step at which they changed.
fn target_changes(ep: &Episode) -> Vec<(usize, BTreeMap<String, f32>)> {
    let mut out = Vec::new();
    if let Some(t) = &ep.meta.targets {
        out.push((0, t.clone()));
    }
    let changes = ep.meta.expert.as_ref().and_then(|e| e.get("target_changes")).and_then(|c| c.as_array());
    for c in changes.into_iter().flatten() {
        let step = c.get("step").and_then(serde_json::Value::as_u64).unwrap_or(0) as usize;
        let t: Option<BTreeMap<String, f32>> = c.get("targets").and_then(|t| serde_json::from_value(t.clone()).ok());
        if let Some(t) = t {
            out.push((step, t));
        }
    }
    out
}

/// Logs `ep` (drawn with `scene`) on the `step` timeline: the scene once, then per step the body
/// transforms, the action, the targets when they change, events, and the reward curves if given.
pub fn log_episode(rec: &Recorder, scene: &SceneDesc, ep: &Episode, rewards: Option<&EpisodeRewards>) -> Result<()> {
    rec.log_scene(scene)?;
    let changes = target_changes(ep);
    let a = ep.meta.action_dim;
    for t in 0..=ep.meta.len {
        rec.set_step(t as i64);
        let n = ep.meta.n_bodies * 7;
        if let Some(p) = ep.poses.get(t * n..(t + 1) * n) {
            rec.log_poses(scene, p)?;
        }
        if t < ep.meta.len
            && let Some(action) = ep.actions.get(t * a..(t + 1) * a)
        {
            rec.action(action)?;
        }
        for (_, targets) in changes.iter().filter(|(s, _)| *s == t) {
            let (axes, values): (Vec<String>, Vec<f32>) = targets.iter().map(|(k, v)| (k.clone(), *v)).unzip();
            rec.axis_scalars("targets", &axes, &values)?;
        }
        for e in ep.meta.events.iter().filter(|e| e.step == t) {
            rec.log("events", &rerun::TextLog::new(e.to_string()))?;
        }
    }
    if let Some(r) = rewards {
        for (i, &step) in r.steps.iter().enumerate() {
            rec.set_step(step as i64);
            let values: Vec<f32> = r.curves.iter().map(|c| c.get(i).copied().unwrap_or(f32::NAN)).collect();
            rec.axis_scalars("rewards", &r.axes, &values)?;
        }
    }
    Ok(())
}
