//! The reward-conditioned flow-matching policy (paper Eq. 4 and appendix "Policy Learning"):
//! 2 observation frames in, a chunk of 16 actions out (8 executed), conditioned on the episode's
//! standardised per-axis rewards with U(+/-0.2) noise in training, 10 Euler steps at inference.
//!
//! FPL policy extraction trains it on every episode of the project (demos and rollouts, no
//! filtering) conditioned on the current reward model's scores for the policy axes.

mod batch;
mod data;
pub mod folder;
mod method;
mod model;
mod net;
mod snapshot;
mod target;
mod train;
mod transformer;

pub use data::{Anchor, EpisodeCond, Inputs, Normalizer, PolicyData, grip_timer, grip_timer_after, task_anchors};

/// Where the policy's anchors are (pegs, target compartments).
pub mod data_consts {
    pub use super::data::{BREAD_TARGET_XY, CAN_TARGET_XY, PEG_LEFT_XY, PEG_RIGHT_XY};
}
pub use batch::{perturb_hand, sample_time};
pub use folder::{PolicyTraining, policies_dir, policy_dir};
pub use method::{Labels, Method};
pub use model::{
    EULER_STEPS, FlowPolicy, GUIDANCE, PolicyConfig, Sampling, TEMPERATURES, check_guidance, check_temperature,
};
pub use net::{Arch, FlowInputs, FlowLayers, FlowNet, FlowNetConfig, PolicyNet};
pub use snapshot::Snapshot;
pub use target::{AUTO_QUANTILE, MAX_SIGMA, Target, quantile};
pub use train::{PolicyTrainOutcome, PolicyTrainSettings, REPORT_EVERY, StepReport, one_step_losses, train};
pub use transformer::{FlowTransformer, TransformerConfig};

use crate::data::{Episode, Project, now_unix_ms};
use crate::{Error, Result};

/// Observation frames the policy sees unless told otherwise (`PolicyOptions::frames`; the
/// reference code's `n_obs_steps`).
pub const N_OBS: usize = 2;
/// The most observation frames a policy may read (`PolicyConfig::check`, `--frames`).
pub const MAX_FRAMES: usize = 16;
/// Actions predicted per chunk.
pub const HORIZON: usize = 16;
/// Actions executed per chunk.
pub const N_EXEC: usize = 8;

/// Sizes and optimiser settings of a policy run.
#[derive(Clone, Debug)]
pub struct PolicyOptions {
    pub train: PolicyTrainSettings,
    pub width: usize,
    pub ctx_width: usize,
    pub n_blocks: usize,
    /// The policy id (folder name); default `<method>-s<seed>`.
    pub id: Option<String>,
    /// Observation frames the network reads: the latest and the `frames - 1` before it.
    pub frames: usize,
    /// Give the network the grip timer (`data::Inputs::grip_timer`; it takes the clock's input).
    pub grip_timer: bool,
    /// Clamp every observation value to its range over the training episodes.
    pub clamp_inputs: bool,
    /// The policy's sampling temperature (`PolicyConfig::temperature`; 1: none).
    pub temperature: f32,
    /// The policy's guidance weight (`PolicyConfig::guidance`; 1: none).
    pub guidance: f32,
    /// The network: the FiLM MLP (`width`, `ctx_width`, `n_blocks`) or the transformer.
    pub arch: Arch,
    /// The per-task settings file these options started from (`methods::task_settings`), if
    /// any; recorded in `training.json`.
    pub settings: Option<String>,
    /// Write the run's state every so many steps and continue from it when the same run is
    /// started again (the file is removed once the policy is saved); None: no snapshots.
    pub snapshot: Option<Snapshot>,
}

impl Default for PolicyOptions {
    fn default() -> Self {
        Self {
            train: PolicyTrainSettings::default(),
            width: 256,
            ctx_width: 128,
            n_blocks: 3,
            id: None,
            frames: N_OBS,
            grip_timer: false,
            clamp_inputs: false,
            temperature: 1.0,
            guidance: 1.0,
            arch: Arch::Mlp,
            settings: None,
            snapshot: None,
        }
    }
}

/// A trained and saved policy.
pub struct TrainedPolicy {
    pub id: String,
    pub dir: std::path::PathBuf,
    pub policy: FlowPolicy,
    pub training: PolicyTraining,
}

/// What a recipe hands to [`train_on`]: episodes, their conditioning and the axes it names.
pub struct Recipe {
    pub method: Method,
    pub episodes: Vec<Episode>,
    pub cond: Vec<EpisodeCond>,
    /// Names of the conditioning dimensions (empty: unconditioned).
    pub axes: Vec<String>,
    pub reward_model: Option<String>,
}

/// A recipe's training data and the config of the policy `opts` describes (the one place both
/// are built: training and the benchmark's export check use it).
pub fn prepare(project: &Project, recipe: &Recipe, opts: &PolicyOptions) -> Result<(PolicyData, PolicyConfig)> {
    let cond_dim = recipe.axes.len();
    let task = project.task();
    let inputs = data::Inputs { clock: opts.grip_timer, grip_timer: opts.grip_timer, clamp: opts.clamp_inputs };
    let data = PolicyData::build(&recipe.episodes, &recipe.cond, task, opts.frames, HORIZON, cond_dim, &inputs)?;
    let first = &recipe.episodes[0].meta;
    let config = PolicyConfig {
        net: FlowNetConfig {
            obs_dim: first.obs_dim,
            n_obs: opts.frames,
            action_dim: first.action_dim,
            horizon: HORIZON,
            cond_dim,
            width: opts.width,
            ctx_width: opts.ctx_width,
            n_blocks: opts.n_blocks,
            time_dim: 32,
            extra_obs: data.norm.obs_mean.len() - first.obs_dim,
            arch: opts.arch.clone(),
            clock: inputs.clock,
            grip_timer: opts.grip_timer,
        },
        norm: data.norm.clone(),
        n_exec: N_EXEC,
        task: task.data_task(),
        method: recipe.method,
        axes: recipe.axes.clone(),
        reward_model: recipe.reward_model.clone(),
        temperature: opts.temperature,
        guidance: opts.guidance,
    };
    Ok((data, config))
}

/// Trains a policy on a recipe and saves it under `policies/<id>/`.
pub fn train_on(
    project: &Project,
    recipe: &Recipe,
    opts: &PolicyOptions,
    progress: &mut dyn FnMut(&StepReport) -> bool,
) -> Result<TrainedPolicy> {
    let _span =
        tracing::info_span!("policy_train", method = %recipe.method, net = opts.arch.name(), steps = opts.train.steps)
            .entered();
    let started = std::time::Instant::now();
    let (data, config) = prepare(project, recipe, opts)?;
    let s = &opts.train;
    let policy = FlowPolicy::new(config, s.seed)?;
    // A snapshot continues only the run it was written by: the same settings, network, data.
    let key = opts.snapshot.as_ref().map(|_| {
        let text = format!(
            "{:?}|{}|{}|{}",
            s,
            serde_json::to_string(&policy.config).unwrap_or_default(),
            data.n,
            recipe.method
        );
        // The samples themselves (new labels change the conditioning but not the sizes).
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let (obs, chunks, cond, weights) =
            (bytes(&data.obs), bytes(&data.chunks), bytes(&data.cond), bytes(&data.weights));
        crate::data::fnv1a_bytes_hex([text.as_bytes(), &obs, &chunks, &cond, &weights])
    });
    let snap = opts.snapshot.as_ref().zip(key.as_deref());
    let outcome = train(&policy, &data, s, progress, snap)?;
    let training = PolicyTraining {
        steps: s.steps,
        batch: s.batch,
        lr: s.lr,
        seed: s.seed,
        cond_noise: s.cond_noise,
        net: opts.arch.name().to_owned(),
        settings: opts.settings.clone(),
        n_episodes: recipe.episodes.len(),
        n_samples: data.n,
        losses: outcome.losses,
        stopped: outcome.stopped,
        seconds: started.elapsed().as_secs_f64(),
        trained_unix_ms: now_unix_ms(),
    };
    let id = opts.id.clone().unwrap_or_else(|| format!("{}-s{}", recipe.method, s.seed));
    let dir = folder::save(project.root(), &id, &policy, &training)?;
    if let Some(snap) = &opts.snapshot {
        // The policy is saved: its snapshot is of no more use.
        match std::fs::remove_file(&snap.path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(Error::io(&snap.path, e)),
            _ => {}
        }
    }
    Ok(TrainedPolicy { id, dir, policy, training })
}
