//! `fpl policy`: its flags and the dispatch to cli/policy.rs.

use std::path::PathBuf;

use clap::Subcommand;

use crate::cli;
use fpl_core::methods::Method;

use crate::cli::args::{NetKind, method_parser};

#[derive(Subcommand)]
pub enum PolicyCommand {
    /// Train a policy on the project's episodes and save it under policies/.
    Train {
        #[arg(long)]
        project: PathBuf,
        /// The method: which episodes the policy trains on and what conditions them.
        #[arg(long, default_value = "fpl", value_parser = method_parser(&Method::ALL))]
        method: Method,
        /// Training steps. This and every option marked "task settings" defaults to the project
        /// task's file in core/src/methods/task_settings/ (the settings the results were made with).
        #[arg(long)]
        steps: Option<usize>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Batch size (task settings).
        #[arg(long)]
        batch: Option<usize>,
        /// Learning rate (task settings).
        #[arg(long)]
        lr: Option<f64>,
        /// The policy id (default: <method>-s<seed>).
        #[arg(long)]
        id: Option<String>,
        /// The network: the FiLM MLP, or the reference code's transformer decoder (d 256, 4
        /// heads, feed-forward 1024, --layers layers; slow on a CPU).
        #[arg(long, value_enum, default_value_t = NetKind::Mlp)]
        net: NetKind,
        /// Width of the MLP (--net mlp) or the transformer's model width (--net transformer).
        #[arg(long)]
        width: Option<usize>,
        /// Decoder layers of the transformer.
        #[arg(long, default_value_t = 8)]
        layers: usize,
        /// Standard deviation (mm) of the hand-position perturbation of training samples.
        #[arg(long, default_value_t = 7.0)]
        hand_noise_mm: f32,
        /// Half-width of the uniform noise added to each conditioning value of a training
        /// sample, in standard deviations of the axis's scores (paper: 0.2; task settings).
        #[arg(long)]
        cond_noise: Option<f32>,
        /// Give the network the grip timer instead of the episode clock: how many control steps
        /// the gripper has been commanded closed in a row (tells a grasp-and-wait that has just
        /// begun from one that has lasted). `--grip-timer=false` turns it off (task settings).
        #[arg(long, num_args = 0..=1, default_missing_value = "true")]
        grip_timer: Option<bool>,
        /// Clamp every observation value to its range over the training episodes before it
        /// reaches the network (a value it never saw vary cannot drive it off its data).
        /// `--clamp-inputs=false` turns it off (task settings).
        #[arg(long, num_args = 0..=1, default_missing_value = "true")]
        clamp_inputs: Option<bool>,
        /// Write the run's state every N steps to policies/<id>.snapshot; the same command run
        /// again after a kill continues from it (to the same weights). 0: no snapshots.
        #[arg(long, default_value_t = 0)]
        snapshot_every: usize,
        /// Sampling temperature saved with the policy: the scale of each action chunk's starting
        /// noise (1: the learned distribution; task settings). `fpl eval --temperature` tries
        /// another without retraining.
        #[arg(long)]
        temperature: Option<f32>,
        /// Guidance weight saved with the policy: each sampling step follows the output at the
        /// conditioning's mean plus W times what the target changes in it (1: none; task
        /// settings). `fpl eval --guidance` tries another without retraining.
        #[arg(long)]
        guidance: Option<f32>,
    },
}

impl PolicyCommand {
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self::Train {
                project,
                method,
                steps,
                seed,
                batch,
                lr,
                id,
                net,
                width,
                layers,
                hand_noise_mm,
                cond_noise,
                grip_timer,
                clamp_inputs,
                snapshot_every,
                temperature,
                guidance,
            } => {
                let task = fpl_core::data::ProjectConfig::read(&project)?.task;
                let settings = fpl_core::methods::task_settings(task)?;
                let mut opts = fpl_core::policy::PolicyOptions {
                    id,
                    width: width.unwrap_or(256),
                    // A method with its own `[method.<name>]` table in the file trains with it.
                    ..settings.policy_options_for(method)
                };
                opts.grip_timer = grip_timer.unwrap_or(opts.grip_timer);
                opts.clamp_inputs = clamp_inputs.unwrap_or(opts.clamp_inputs);
                opts.train.steps = steps.unwrap_or(opts.train.steps);
                opts.train.seed = seed;
                opts.train.batch = batch.unwrap_or(opts.train.batch);
                opts.train.lr = lr.unwrap_or(opts.train.lr);
                opts.train.hand_noise_m = hand_noise_mm / 1000.0;
                opts.train.cond_noise = cond_noise.unwrap_or(opts.train.cond_noise);
                opts.temperature = temperature.unwrap_or(opts.temperature);
                opts.guidance = guidance.unwrap_or(opts.guidance);
                if net == NetKind::Transformer {
                    let d = width.unwrap_or(256);
                    opts.arch = fpl_core::policy::Arch::Transformer(fpl_core::policy::TransformerConfig {
                        d_model: d,
                        heads: 4,
                        d_ff: 4 * d,
                        layers,
                    });
                }
                if snapshot_every > 0 {
                    let id = opts.id.clone().unwrap_or_else(|| format!("{}-s{seed}", method.name()));
                    fpl_core::data::check_id("--id", &id)?;
                    let path = fpl_core::policy::policies_dir(&project).join(format!("{id}.snapshot"));
                    opts.snapshot = Some(fpl_core::policy::Snapshot { path, every: snapshot_every });
                }
                print!("{}", cli::policy::train(&project, method, &opts)?);
                Ok(())
            }
        }
    }
}
