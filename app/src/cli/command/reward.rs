//! `fpl reward`: its flags and the dispatch to cli/reward.rs and its neighbours.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Subcommand;

use crate::cli;
use crate::cli::args::ModeArg;

/// `fpl reward train`.
#[derive(clap::Args)]
pub struct RewardTrainArgs {
    #[arg(long)]
    project: PathBuf,
    #[arg(long, value_enum, default_value_t = ModeArg::Text)]
    mode: ModeArg,
    #[arg(long, default_value_t = 80)]
    epochs: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// AdamW learning rate.
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    /// Comparisons per batch.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Observation stride (every n-th step is a token).
    #[arg(long, default_value_t = 4)]
    stride: usize,
    /// Weight of the marks in the loss: each marked episode's change of reward put within 10
    /// steps of its mark, flat elsewhere (no effect on labels without marks).
    #[arg(long, default_value_t = fpl_core::reward::MARK_WEIGHT)]
    mark_weight: f64,
    /// The position code added to every token, the transformer's sinusoids slowed 16 or 64
    /// times so that no channel ripples within an event (default: the project task's settings
    /// file, core/src/methods/task_settings/<task>.toml).
    #[arg(long, value_enum)]
    position: Option<cli::args::PositionArg>,
    /// Train on Equal verdicts too, towards equal returns on that axis (soft label 1/2, the
    /// reference code's loss); `--ties=false` drops them (the paper's Eq. 1). Default: the
    /// project task's settings file.
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    ties: Option<bool>,
    /// After choosing the epoch count on the train/validation split, train again on every pair
    /// for that many epochs and save those weights (the printed validation accuracy is the split
    /// run's). Default: the project task's settings file.
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    refit: Option<bool>,
    /// Keep the last epoch's weights (the reference code's) instead of the epoch with the best
    /// mean validation accuracy. Default: the project task's settings file.
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    keep_last: Option<bool>,
    /// The saved model's name (default reward-<mode>-s<seed>); it becomes the current model.
    #[arg(long)]
    name: Option<String>,
}

impl RewardTrainArgs {
    /// The project, the conditioning mode and the training options (what is not given comes
    /// from the project task's settings file).
    fn into_parts(self) -> anyhow::Result<(PathBuf, ModeArg, fpl_core::reward::RewardOptions)> {
        let task = fpl_core::data::ProjectConfig::read(&self.project)?.task;
        let base = fpl_core::methods::task_settings(task)?.reward_options(fpl_core::reward::RewardOptions::default());
        let opts = fpl_core::reward::RewardOptions {
            epochs: self.epochs,
            seed: self.seed,
            lr: self.lr,
            batch: self.batch,
            stride: self.stride,
            mark_weight: self.mark_weight,
            position: self.position.map_or(base.position, cli::args::PositionArg::position),
            ties: self.ties.unwrap_or(base.ties),
            refit: self.refit.unwrap_or(base.refit),
            keep_last: self.keep_last.unwrap_or(base.keep_last),
            name: self.name,
            ..base
        };
        Ok((self.project, self.mode, opts))
    }
}

#[derive(Subcommand)]
pub enum RewardCommand {
    /// Train on the project's labels (multi-axis Bradley-Terry) and score every episode.
    Train(RewardTrainArgs),
    /// Per-axis summaries of the current model's scores, or of one typed axis.
    Score {
        #[arg(long)]
        project: PathBuf,
        #[arg(long)]
        axis: Option<String>,
    },
    /// Where each axis puts its credit: per axis, the share of episodes whose largest per-step
    /// reward lies within 10 steps of the axis's ground-truth event, and the median offset.
    Localize {
        #[arg(long)]
        project: PathBuf,
        /// The reward model (default: the project's current one).
        #[arg(long)]
        model: Option<String>,
        /// Another model's curves against the same events: a model of this project, or a model
        /// folder of a project with the same episodes (e.g. a single-preference model,
        /// OTHER/models/NAME).
        #[arg(long)]
        compare: Option<String>,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Whether text conditioning carries meaning: held-out accuracy per axis with the labels'
    /// phrasings beside the accuracy with sentences that describe the axis (never trained on).
    Paraphrases {
        #[arg(long)]
        project: PathBuf,
        /// A text-mode reward model (default: the project's current one).
        #[arg(long)]
        model: Option<String>,
        /// A description of your own, AXIS=SENTENCE (repeatable).
        #[arg(long = "add")]
        add: Vec<String>,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// The reward-analysis figure (PNG): one episode's per-step reward on every axis with its
    /// events marked, and another model's curve (a single-preference model) below on the same steps.
    Figure {
        #[arg(long)]
        project: PathBuf,
        /// The reward model (default: the project's current one).
        #[arg(long)]
        model: Option<String>,
        /// The model below: a model of this project, or OTHER/models/NAME of a project with the
        /// same episodes.
        #[arg(long)]
        compare: String,
        /// The episode (default: the first with the most placements).
        #[arg(long)]
        episode: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// The per-step reward curve of an episode along an axis, as CSV.
    Curve {
        #[arg(long)]
        project: PathBuf,
        #[arg(long)]
        episode: String,
        #[arg(long)]
        axis: String,
        /// Write the CSV here instead of printing it.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

impl RewardCommand {
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self::Train(args) => {
                let (project, mode, opts) = args.into_parts()?;
                print!("{}", cli::reward::train(&project, mode, &opts)?);
                Ok(())
            }
            Self::Score { project, axis } => {
                print!("{}", cli::reward::score(&project, axis.as_deref())?);
                Ok(())
            }
            Self::Localize { project, model, compare, json } => {
                print!("{}", cli::reward::localize(&project, model.as_deref(), compare.as_deref(), json)?);
                Ok(())
            }
            Self::Paraphrases { project, model, add, json } => {
                print!("{}", cli::paraphrase::paraphrases(&project, model.as_deref(), &add, json)?);
                Ok(())
            }
            Self::Figure { project, model, compare, episode, out } => {
                print!(
                    "{}",
                    cli::reward_figure::figure(&project, model.as_deref(), &compare, episode.as_deref(), &out)?
                );
                Ok(())
            }
            Self::Curve { project, episode, axis, out } => {
                let csv = cli::reward::curve(&project, &episode, &axis)?;
                match out {
                    Some(path) => {
                        std::fs::write(&path, csv).with_context(|| format!("cannot write {}", path.display()))?;
                        println!("wrote {}", path.display());
                    }
                    None => print!("{csv}"),
                }
                Ok(())
            }
        }
    }
}
