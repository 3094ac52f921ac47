//! What the Steer view needs before an episode can run, loaded off the UI thread: the policy, the
//! task it drives (checked to fit), the dataset's distribution of each policy axis, the task's
//! evaluation target, the reward model for live curves (optional) and the scene.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use fpl_core::data::{Project, SceneDesc, TaskKind};
use fpl_core::methods::Ask;
use fpl_core::policy::{FlowPolicy, Target};
use fpl_core::reward::LoadedReward;

/// A policy ready to steer.
pub struct SteerSetup {
    pub root: PathBuf,
    pub policy_id: String,
    pub policy: Arc<FlowPolicy>,
    pub kind: TaskKind,
    /// The task's horizon in control steps.
    pub horizon: usize,
    pub scene: Arc<SceneDesc>,
    /// Per policy axis, the standardised conditioning values of the training episodes.
    pub distribution: Vec<Vec<f32>>,
    /// The task's evaluation target for this policy (`fpl_core::eval::recipe_target`): what
    /// the experiment and `fpl eval --auto-target` ask of it.
    pub auto: Target,
    /// The reward model scoring the live episode, if the project has one that loads.
    pub reward: Option<LoadedReward>,
    /// Why there are no reward curves (or why the distribution is missing).
    pub notes: Vec<String>,
}

impl SteerSetup {
    /// The policy's axis names.
    pub fn axes(&self) -> &[String] {
        &self.policy.config.axes
    }
}

/// Loads policy `policy_id` of the project in `root`; the error says which file or mismatch.
pub fn load_setup(root: &Path, policy_id: &str) -> Result<SteerSetup, String> {
    let project = Project::open(root).map_err(|e| format!("cannot open {}: {e}", root.display()))?;
    let policy = fpl_core::policy::folder::load(root, policy_id).map_err(|e| format!("policy {policy_id}: {e}"))?;
    let kind = project.task();
    let task = fpl_core::sim::make_task(kind).map_err(|e| format!("cannot build the task {kind}: {e}"))?;
    let cfg = &policy.config;
    if cfg.task != kind.data_task() || cfg.net.obs_dim != task.obs_dim() {
        return Err(format!(
            "policy {policy_id} ({}) does not fit this project: it was trained on {} with {}-D observations; the \
             project's task {kind} has {}-D observations",
            fpl_core::policy::policy_dir(root, policy_id).display(),
            cfg.task,
            cfg.net.obs_dim,
            task.obs_dim()
        ));
    }
    let mut notes = Vec::new();
    let k = cfg.axes.len();
    let (distribution, auto) = match fpl_core::methods::recipe(&project, cfg.method) {
        Ok(r) => {
            let distribution = (0..k)
                .map(|a| {
                    r.cond.iter().flat_map(|c| c.per_step.iter().filter_map(move |row| row.get(a).copied())).collect()
                })
                .collect();
            let auto = fpl_core::eval::recipe_target(&r, kind, Ask::Best).unwrap_or_else(|e| {
                notes.push(format!("the automatic target is zero: {e}"));
                Target::zero(k)
            });
            (distribution, auto)
        }
        Err(e) => {
            notes.push(format!("no data distribution for the sliders: {e}"));
            (vec![Vec::new(); k], Target::zero(k))
        }
    };
    let reward = match fpl_core::reward::load(&project, None) {
        Ok(r) => Some(r),
        Err(e) => {
            notes.push(format!("reward curves hidden: {e}"));
            None
        }
    };
    let scene = project.scene().unwrap_or_else(|_| task.scene());
    Ok(SteerSetup {
        root: root.to_path_buf(),
        policy_id: policy_id.to_owned(),
        policy: Arc::new(policy),
        kind,
        horizon: task.horizon(),
        scene: Arc::new(scene),
        distribution,
        auto,
        reward,
        notes,
    })
}
