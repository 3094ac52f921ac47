//! `fpl`: the FPL Workbench. With no arguments it opens the workbench window; subcommands run the
//! head-less path (demos, annotation, training, evaluation, experiments, export).
#![allow(clippy::print_stdout, reason = "a command-line tool reports on stdout")]

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use fpl_app::cli;
use fpl_app::cli::args::{DatasetArg, FormatArg, MethodArg, ModeArg, NetKind, PredictArg, TaskArg};

#[derive(Parser)]
#[command(name = "fpl", version, about = "Freeform Preference Learning workbench")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the workbench window (the default when no subcommand is given): the last project,
    /// or on first run the default Bimodal Square project (its demos are generated if absent).
    Gui {
        /// Open this project folder instead.
        #[arg(long)]
        project: Option<PathBuf>,
    },
    /// Print the fpl version and the MuJoCo library version linked at run time.
    Version,
    /// Write the project as one bundle file for the web build: episodes with their recorded
    /// poses, scene, preferences, and the current reward model's scores and per-step curves.
    ExportWeb {
        #[arg(long)]
        project: PathBuf,
        /// The bundle file (default: `<project>/<name>.fplweb`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write recorded episodes (with the current reward model's curves) to a Rerun .rrd file.
    ExportRrd {
        #[arg(long)]
        project: PathBuf,
        /// The episode to export.
        #[arg(long, conflicts_with = "all")]
        episode: Option<String>,
        /// Export every episode of the project (each under `episodes/<id>/`).
        #[arg(long)]
        all: bool,
        /// The .rrd file (default: `<project>/recordings/<episode or all>.rrd`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Make a project from a robomimic HDF5 file or a LeRobot dataset folder (v2.1, v3.0). The
    /// episodes' state and actions are copied; camera frames stay in the dataset's files.
    Import {
        #[arg(long, value_enum)]
        from: DatasetArg,
        /// The HDF5 file, or the LeRobot dataset's root folder (the one holding meta/info.json).
        source: PathBuf,
        /// The new project folder (must not exist, or be empty).
        #[arg(long)]
        project: PathBuf,
        /// robomimic: the low-dim observation keys to concatenate, in this order (default: every
        /// low-dim key, sorted).
        #[arg(long, value_delimiter = ',')]
        obs_keys: Option<Vec<String>>,
        /// LeRobot: the state columns, in this order (default: observation.state).
        #[arg(long, value_delimiter = ',', conflicts_with = "obs_keys")]
        state_key: Option<Vec<String>>,
        /// The cameras to keep (default: every image key or video feature). Repeatable.
        #[arg(long)]
        camera: Vec<String>,
    },
    /// Generate a task's scripted demo dataset into a project folder.
    Demos {
        #[arg(long, value_enum)]
        task: TaskArg,
        /// Number of demos (the paper: 200 for bimodal-square, 300 for object-rearrangement).
        #[arg(long)]
        n: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The project folder (created if absent).
        #[arg(long)]
        project: PathBuf,
        /// Replace the demos already in the project.
        #[arg(long)]
        force: bool,
        /// With --force: retract the labels on demos that the replacement changes (otherwise
        /// such a replacement is refused).
        #[arg(long)]
        discard_labels: bool,
        /// Which demo mix (Object Rearrangement).
        #[arg(long, value_enum, default_value = "handling")]
        mix: cli::args::MixArg,
    },
    /// Label pairs with a simulated annotator (interactive annotation is in the workbench).
    Annotate {
        /// Use the simulated annotator (required on the command line).
        #[arg(long)]
        oracle: bool,
        /// Number of pairs to label.
        #[arg(long)]
        pairs: usize,
        #[arg(long)]
        project: PathBuf,
        /// One "overall quality" verdict per pair instead of one per axis.
        #[arg(long)]
        single: bool,
        /// Probability that a verdict is flipped.
        #[arg(long, default_value_t = 0.0)]
        mistake_rate: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Pairs the current reward model is least sure about first (the workbench's
        /// most-uncertain queue) instead of uniform pairs.
        #[arg(long)]
        uncertain: bool,
        /// Share of the labels on axes that have an event (not speed) that carry marks: the
        /// event's step in each episode of the pair that has it, off by N(0, 3^2) steps.
        #[arg(long, default_value_t = 0.0)]
        marks: f64,
    },
    /// The axis vocabulary, suggested synonym groups and the policy axes.
    Axes {
        #[arg(long)]
        project: PathBuf,
        /// Save the suggested groups as the project's policy axes.
        #[arg(long)]
        confirm: bool,
        /// Similarity threshold for suggestions.
        #[arg(long)]
        threshold: Option<f32>,
    },
    /// Serve the project to several annotators in their browsers: pairs handed out per person,
    /// every label written into the project's store (`fpl serve add-annotator NAME` first).
    #[command(args_conflicts_with_subcommands = true)]
    Serve {
        #[command(subcommand)]
        command: Option<ServeCommand>,
        #[command(flatten)]
        args: ServeArgs,
    },
    /// Export or import preferences.
    Prefs {
        #[command(subcommand)]
        command: PrefsCommand,
    },
    /// Train a reward-conditioned flow-matching policy.
    Policy {
        #[command(subcommand)]
        command: PolicyCommand,
    },
    /// Evaluate a policy over a grid of targets on two axes (the same seeds in every cell):
    /// success, T1S and where the nut went per cell, as tables and a heat map PNG.
    EvalGrid {
        #[arg(long)]
        project: PathBuf,
        /// The policy id (a folder under policies/)
        #[arg(long)]
        policy: String,
        #[arg(long, value_enum)]
        task: TaskArg,
        /// The horizontal axis and its targets in sigma units, e.g. "speed=-1,0,1,2,3".
        #[arg(long)]
        x: String,
        /// The vertical axis and its targets, e.g. "right peg=-1,1".
        #[arg(long)]
        y: String,
        /// Rollouts per cell.
        #[arg(long, default_value_t = 20)]
        episodes: usize,
        /// Write the heat map here (PNG).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Sample at this temperature instead of the one saved with the policy.
        #[arg(long)]
        temperature: Option<f32>,
        /// Sample with this guidance weight instead of the one saved with the policy.
        #[arg(long)]
        guidance: Option<f32>,
    },
    /// Evaluate a policy in the simulator at a target and print the paper's metrics.
    Eval {
        #[arg(long)]
        project: PathBuf,
        /// The policy id (a folder under policies/).
        #[arg(long)]
        policy: String,
        #[arg(long, value_enum)]
        task: TaskArg,
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// Per-axis target in sigma units, e.g. "speed=1.5,right peg=1.5" (unnamed axes: 0).
        #[arg(long, conflicts_with = "auto_target")]
        target: Option<String>,
        /// The experiment's target: per axis, the project task's `[eval]` rule over the
        /// dataset's standardised scores (default the 90th percentile; Bimodal Square: speed
        /// at +2 sigma, the peg at its 90th percentile, or its 10th for the inverted task).
        #[arg(long)]
        auto_target: bool,
        /// Add the rollouts to the project (source = rollout) so they can be annotated.
        #[arg(long)]
        record: bool,
        /// Sample at this temperature instead of the one saved with the policy.
        #[arg(long)]
        temperature: Option<f32>,
        /// Sample with this guidance weight instead of the one saved with the policy.
        #[arg(long)]
        guidance: Option<f32>,
    },
    /// Run every method from scratch per seed and write the paper's tables and plots (resumes a
    /// killed run in the same --out).
    Experiment(Box<cli::experiment::ExperimentArgs>),
    /// The paper's Algorithm 1 with the simulated annotator: label pairs, retrain the reward,
    /// train the FPL policy, roll it out, add the rollouts to the pool; repeated.
    Loop {
        #[arg(long)]
        project: PathBuf,
        #[arg(long, default_value_t = 1)]
        iterations: usize,
        /// New pairs per iteration.
        #[arg(long, default_value_t = 50)]
        pairs: usize,
        /// Rollouts added per iteration.
        #[arg(long, default_value_t = 50)]
        rollouts: usize,
        /// Policy training steps per iteration.
        #[arg(long, default_value_t = 12000)]
        steps: usize,
        #[arg(long, default_value_t = 50)]
        reward_epochs: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Train the reward model, score episodes, print reward curves.
    Reward {
        #[command(subcommand)]
        command: RewardCommand,
    },
    /// Facts about the simulated tasks.
    Sim {
        #[command(subcommand)]
        command: SimCommand,
    },
    /// Benchmarks (numbers for BENCHMARKS.md).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

/// `fpl serve` without a subcommand: run the server.
#[derive(clap::Args)]
struct ServeArgs {
    #[arg(long)]
    project: Option<PathBuf>,
    /// The address to listen on; anything but a loopback address is reachable from other machines.
    #[arg(long, default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// The annotators file of 'name token' lines (default: annotators.txt in the project).
    #[arg(long)]
    annotators: Option<PathBuf>,
    /// Labels wanted per pair: above 1, a labelled pair goes to further annotators (agreement).
    #[arg(long, default_value_t = 1)]
    overlap: usize,
    /// How long a handed-out pair waits for its answer before it goes back to the pool.
    #[arg(long, default_value = "10m", value_parser = cli::serve::parse_lease)]
    lease: std::time::Duration,
    /// The web build's folder (default: $CARGO_TARGET_DIR/web-dist or target/web-dist, where
    /// scripts/build_web.sh writes it).
    #[arg(long)]
    web: Option<PathBuf>,
    /// A connection that neither reads nor writes for this long is closed.
    #[arg(long, default_value = "30s", value_parser = cli::serve::parse_lease)]
    idle: std::time::Duration,
    /// Connections open at once; a further one waits until one closes.
    #[arg(long, default_value_t = 1024)]
    max_connections: usize,
}

#[derive(Subcommand)]
enum ServeCommand {
    /// Add an annotator: prints their token and the URL that carries it.
    AddAnnotator {
        name: String,
        #[arg(long)]
        project: PathBuf,
        #[arg(long)]
        annotators: Option<PathBuf>,
        /// The server's address as annotators reach it, for the printed URL.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        url: String,
    },
}

#[derive(Subcommand)]
enum PrefsCommand {
    /// Write the active pairs as the FPL reference layout (a folder per pair) or CSV.
    Export {
        #[arg(long)]
        project: PathBuf,
        #[arg(long, value_enum)]
        format: FormatArg,
        #[arg(long)]
        out: PathBuf,
    },
    /// Merge pairs from an FPL-layout folder or a JSONL preference file into the project.
    Import {
        #[arg(long)]
        project: PathBuf,
        from: PathBuf,
    },
}

#[derive(Subcommand)]
enum PolicyCommand {
    /// Train a policy on the project's episodes and save it under policies/.
    Train {
        #[arg(long)]
        project: PathBuf,
        #[arg(long, value_enum, default_value_t = MethodArg::Fpl)]
        method: MethodArg,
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
        /// Also give the network the episode's control step (the episode clock).
        #[arg(long)]
        clock: bool,
        /// The network: the FiLM MLP, or the reference code's transformer decoder (d 256, 4
        /// heads, feed-forward 1024, --layers layers; slow on a CPU).
        #[arg(long, value_enum, default_value_t = NetKind::Mlp)]
        net: NetKind,
        /// Width of the MLP (--net mlp) or the transformer's model width (--net transformer).
        #[arg(long)]
        width: Option<usize>,
        /// Number of hidden layers of the MLP.
        #[arg(long, default_value_t = 3)]
        blocks: usize,
        /// Decoder layers of the transformer.
        #[arg(long, default_value_t = 8)]
        layers: usize,
        /// What the network outputs: the clean chunk (action) or the flow's velocity.
        #[arg(long, value_enum, default_value_t = PredictArg::Action)]
        predict: PredictArg,
        /// Standard deviation (mm) of the hand-position perturbation of training samples.
        #[arg(long, default_value_t = 7.0)]
        hand_noise_mm: f32,
        /// Half-width of the uniform noise added to each conditioning value of a training
        /// sample, in standard deviations of the axis's scores (paper: 0.2; task settings).
        #[arg(long)]
        cond_noise: Option<f32>,
        /// Dropout rate of the network's hidden units during training (0: off).
        #[arg(long, default_value_t = 0.0)]
        dropout: f32,
        /// Keep the best of the checkpoints of the second half of training, scored by this many
        /// simulator rollouts each at the task's evaluation target, as `fpl eval --auto-target`
        /// (seeds of their own, never those of `fpl eval`); 0: keep the last weights (task settings).
        #[arg(long)]
        select: Option<usize>,
        /// Motion-history lags in control steps, comma separated (e.g. 8,16,32,64): the network
        /// also reads how far the hand was that many steps ago. "none" for no history.
        #[arg(long, default_value = "none")]
        history: String,
        /// Observation frames the network reads, the latest and those before it (1 to 16; task
        /// settings).
        #[arg(long)]
        frames: Option<usize>,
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

/// `fpl reward train`.
#[derive(clap::Args)]
struct RewardTrainArgs {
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
    /// Attention window in tokens (default: the whole prefix).
    #[arg(long)]
    window: Option<usize>,

    /// Transformer width.
    #[arg(long, default_value_t = 64)]
    d_model: usize,
    /// Weight of the per-step rewards' total variation (mean over episodes of sum |g_t|) in
    /// the loss: favours curves that are flat except where something happens.
    #[arg(long, default_value_t = 0.0)]
    tv: f64,
    /// Weight of the marks in the loss: each marked episode's change of reward put within 10
    /// steps of its mark, flat elsewhere (no effect on labels without marks).
    #[arg(long, default_value_t = fpl_core::reward::MARK_WEIGHT)]
    mark_weight: f64,
    /// The position code added to every token, the transformer's sinusoids slowed 16 or 64
    /// times so that no channel ripples within an event (default: the project task's settings
    /// file, core/src/methods/task_settings/<task>.toml).
    #[arg(long, value_enum)]
    position: Option<cli::args::PositionArg>,
    /// What each step's reward is: the increase of the head's value along the prefix, or the
    /// value itself (every step trained, the paper's sum of per-prefix scores).
    #[arg(long, value_enum, default_value = "increment")]
    step_reward: cli::args::StepRewardArg,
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
            window: self.window,
            d_model: self.d_model,
            total_variation: self.tv,
            mark_weight: self.mark_weight,
            position: self.position.map_or(base.position, cli::args::PositionArg::position),
            step_reward: self.step_reward.step_reward(),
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
enum RewardCommand {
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
    /// reward lies within --window steps of the axis's ground-truth event, and the median offset.
    Localize {
        #[arg(long)]
        project: PathBuf,
        /// The reward model (default: the project's current one).
        #[arg(long)]
        model: Option<String>,
        #[arg(long, default_value_t = 10)]
        window: i64,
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

#[derive(Subcommand)]
enum SimCommand {
    /// Dimensions, horizon and oracle axes of a task.
    Info {
        #[arg(long, value_enum)]
        task: TaskArg,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Env steps/s vs a bare `mj_step` loop on the same model, and demo generation time.
    Sim {
        #[arg(long, value_enum, default_value_t = TaskArg::BimodalSquare)]
        task: TaskArg,
        #[arg(long, default_value_t = 4000)]
        steps: usize,
        /// Demos to generate for the wall-time figure (0 skips it).
        #[arg(long, default_value_t = 200)]
        demos: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// Policy training steps/s, chunk inference latency and evaluation episodes/s.
    Policy {
        #[arg(long, default_value_t = 500)]
        steps: usize,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Also write the initial weights, one batch and our losses on it for the PyTorch reference.
        #[arg(long)]
        export: Option<PathBuf>,
    },
    /// Text-encoder (all-MiniLM-L6-v2) embeddings/s on the texts of a file (one per line); prints JSON.
    Encoder {
        #[arg(long)]
        texts: PathBuf,
        #[arg(long, default_value_t = 32)]
        batch: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Write the first 8 embeddings here (JSON), for the reference's check.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Reward-model training steps/s and episodes scored/s on a generated project.
    Reward {
        #[arg(long, default_value_t = 20)]
        epochs: usize,
        /// Also write a fresh model, the first epoch's batches and our losses for the PyTorch
        /// reference, and time optimizer steps on those batches.
        #[arg(long)]
        export: Option<PathBuf>,
    },
    /// `fpl serve` under concurrent clients: submissions/s (each fsynced), next-pair and submit
    /// latency, server memory.
    Serve {
        #[arg(long, default_value_t = 300)]
        episodes: usize,
        #[arg(long, default_value_t = 8)]
        clients: usize,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// `fpl serve` under load and faults: clients submitting, undoing and fetching bundles, a
    /// client holding idle connections open, the server SIGKILLed and restarted; throughput,
    /// latency, and acknowledged labels lost or duplicated.
    ServeFaults {
        #[arg(long, default_value_t = 16)]
        clients: usize,
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        #[arg(long, default_value_t = 1000)]
        idle: usize,
        #[arg(long, default_value_t = 2)]
        kills: usize,
    },
    /// Camera-frame latency of an imported project's episodes: opening a camera, then each frame
    /// playing forward, scrubbing to random steps, stepping back (the views' reads).
    Frames {
        #[arg(long)]
        project: PathBuf,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
    },
    /// CPU time of an Annotate and an Inspect frame with two 500-step episodes playing, project-open
    /// time, and the time until a new pair's curves are drawn.
    Gui {
        #[arg(long, default_value_t = 600)]
        frames: usize,
        /// Episodes in the project whose opening is timed.
        #[arg(long, default_value_t = 300)]
        episodes: usize,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    // Training, scoring and benchmark commands reuse freed buffers; the workbench keeps glibc's
    // defaults (it runs for hours, and gives memory back between jobs).
    if !matches!(cli.command, None | Some(Command::Gui { .. })) {
        keep_freed_memory();
    }
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line per cause, no backtrace: these are messages for the user.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Tells glibc's allocator to keep freed memory for reuse instead of handing it back to the kernel
/// at once. candle gives every tensor operation a fresh output buffer; with glibc's defaults the
/// large ones are mapped and unmapped each time, so training paid a page fault for every page of
/// every intermediate tensor. Measured with `fpl bench reward --epochs 4` on one thread: 2.3-2.45 s
/// per epoch before, 1.8 s after (BENCHMARKS.md).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code, reason = "mallopt is the only way to set these parameters")]
fn keep_freed_memory() {
    // SAFETY: mallopt only sets allocator parameters; it runs before any other thread exists.
    unsafe {
        // 32 MiB is glibc's upper bound for the mmap threshold on 64-bit.
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

/// With several experiment jobs, each job's matrix products run on its own thread: candle hands
/// them to one shared rayon pool otherwise, where two jobs' products queue behind each other and
/// its workers spin waiting (two jobs on one thread each beat one job on two: a policy step on
/// two threads does about a quarter more work in all, BENCHMARKS.md). A `RAYON_NUM_THREADS` the
/// user set is kept.
#[allow(unsafe_code, reason = "setting an environment variable is unsafe in edition 2024")]
fn one_numeric_thread_per_job() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: no other thread exists yet (the experiment's jobs start after this), so nothing
        // reads the environment concurrently.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command.unwrap_or(Command::Gui { project: None }) {
        Command::Gui { project } => run_workbench(project),
        Command::Version => {
            println!("fpl {}", fpl_core::VERSION);
            println!("MuJoCo {}", fpl_core::sim::mujoco_version());
            Ok(())
        }
        Command::Import { from, source, project, obs_keys, state_key, camera } => {
            let options = fpl_core::dataset::ImportOptions {
                obs_keys: obs_keys.or(state_key),
                cameras: (!camera.is_empty()).then_some(camera),
            };
            print!("{}", cli::import::run(from.format(), &source, &project, &options)?);
            Ok(())
        }
        Command::Demos { task, n, seed, project, force, discard_labels, mix } => {
            print!("{}", cli::demos::run_with(task.kind(), n, seed, &project, force, discard_labels, mix.mix())?);
            Ok(())
        }
        Command::Annotate { oracle, pairs, project, single, mistake_rate, seed, uncertain, marks } => {
            if !oracle {
                anyhow::bail!(
                    "interactive annotation happens in the workbench (run `fpl`); pass --oracle to label with the simulated annotator"
                );
            }
            let args =
                cli::annotate::AnnotateArgs { project: &project, pairs, single, mistake_rate, seed, uncertain, marks };
            print!("{}", cli::annotate::run(&args)?);
            Ok(())
        }
        Command::Serve { command: Some(ServeCommand::AddAnnotator { name, project, annotators, url }), .. } => {
            print!("{}", cli::serve::add_annotator(&project, annotators.as_deref(), &name, &url)?);
            Ok(())
        }
        Command::Serve { command: None, args } => {
            let project = args.project.context("fpl serve needs --project DIR")?;
            fpl_app::serve::run(&fpl_app::serve::ServeOptions {
                project,
                bind: args.bind,
                annotators: args.annotators,
                overlap: args.overlap,
                lease: args.lease,
                web: args.web,
                idle: args.idle,
                max_connections: args.max_connections,
            })
        }
        Command::Axes { project, confirm, threshold } => {
            print!("{}", cli::axes::run(&project, confirm, threshold)?);
            Ok(())
        }
        Command::ExportWeb { project, out } => {
            print!("{}", cli::export_web::run(&project, out.as_deref())?);
            Ok(())
        }
        Command::ExportRrd { project, episode, all, out } => {
            print!("{}", cli::export_rrd::run(&project, episode.as_deref(), all, out.as_deref())?);
            Ok(())
        }
        Command::Prefs { command: PrefsCommand::Export { project, format, out } } => {
            print!("{}", cli::prefs::export(&project, format.format(), &out)?);
            Ok(())
        }
        Command::Prefs { command: PrefsCommand::Import { project, from } } => {
            print!("{}", cli::prefs::import(&project, &from)?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Train(args) } => {
            let (project, mode, opts) = args.into_parts()?;
            print!("{}", cli::reward::train(&project, mode, &opts)?);
            Ok(())
        }
        Command::Policy {
            command:
                PolicyCommand::Train {
                    project,
                    method,
                    steps,
                    seed,
                    batch,
                    lr,
                    id,
                    clock,
                    net,
                    width,
                    blocks,
                    layers,
                    predict,
                    hand_noise_mm,
                    cond_noise,
                    dropout,
                    select,
                    history,
                    frames,
                    grip_timer,
                    clamp_inputs,
                    snapshot_every,
                    temperature,
                    guidance,
                },
        } => {
            let history = cli::policy::parse_lags(&history)?;
            let task = fpl_core::data::ProjectConfig::read(&project)?.task;
            let settings = fpl_core::methods::task_settings(task)?;
            let mut opts = fpl_core::policy::PolicyOptions {
                id,
                clock,
                width: width.unwrap_or(256),
                n_blocks: blocks,
                history,
                // A method with its own `[method.<name>]` table in the file trains with it.
                ..fpl_core::methods::Method::parse(method.name())
                    .map_or_else(|_| settings.policy_options(), |m| settings.policy_options_for(m))
            };
            opts.frames = frames.unwrap_or(opts.frames);
            if !(1..=fpl_core::policy::MAX_FRAMES).contains(&opts.frames) {
                anyhow::bail!(
                    "--frames: {} observation frames; give 1 to {}",
                    opts.frames,
                    fpl_core::policy::MAX_FRAMES
                );
            }
            opts.grip_timer = grip_timer.unwrap_or(opts.grip_timer);
            opts.clamp_inputs = clamp_inputs.unwrap_or(opts.clamp_inputs);
            opts.train.steps = steps.unwrap_or(opts.train.steps);
            opts.train.seed = seed;
            opts.train.batch = batch.unwrap_or(opts.train.batch);
            opts.train.lr = lr.unwrap_or(opts.train.lr);
            opts.train.hand_noise_m = hand_noise_mm / 1000.0;
            opts.train.cond_noise = cond_noise.unwrap_or(opts.train.cond_noise);
            opts.train.dropout = dropout;
            opts.temperature = temperature.unwrap_or(opts.temperature);
            opts.guidance = guidance.unwrap_or(opts.guidance);
            if let Some(select) = select {
                opts.select = fpl_core::policy::Selection::rollouts(select);
            }
            if net == NetKind::Transformer {
                let d = width.unwrap_or(256);
                opts.arch = fpl_core::policy::Arch::Transformer(fpl_core::policy::TransformerConfig {
                    d_model: d,
                    heads: 4,
                    d_ff: 4 * d,
                    layers,
                });
            }
            opts.predict = predict.prediction();
            if snapshot_every > 0 {
                let id = opts.id.clone().unwrap_or_else(|| format!("{}-s{seed}", method.name()));
                fpl_core::data::check_id("--id", &id)?;
                let path = fpl_core::policy::policies_dir(&project).join(format!("{id}.snapshot"));
                opts.snapshot = Some(fpl_core::policy::Snapshot { path, every: snapshot_every });
            }
            print!("{}", cli::policy::train(&project, method.name(), &opts)?);
            Ok(())
        }
        Command::Experiment(args) => {
            let tune_jobs = match &args.command {
                Some(cli::experiment::ExperimentCommand::Tune { jobs, .. }) => *jobs,
                _ => 1,
            };
            if (args.command.is_none() && args.jobs > 1) || tune_jobs > 1 {
                one_numeric_thread_per_job();
            }
            print!("{}", cli::experiment::run(&args)?);
            Ok(())
        }
        Command::Loop { project, iterations, pairs, rollouts, steps, reward_epochs, seed } => {
            let task = fpl_core::data::ProjectConfig::read(&project)?.task;
            let settings = fpl_core::methods::task_settings(task)?;
            let mut popts = settings.policy_options();
            popts.train.steps = steps;
            popts.train.seed = seed;
            let opts = fpl_core::eval::iterate::IterateOptions {
                iterations,
                pairs,
                rollouts,
                seed,
                reward: settings.reward_options(fpl_core::reward::RewardOptions {
                    epochs: reward_epochs,
                    stride: 8,
                    seed,
                    ..Default::default()
                }),
                policy: popts,
            };
            print!("{}", cli::iterate::run(&project, &opts)?);
            Ok(())
        }
        Command::EvalGrid { project, policy, task, x, y, episodes, out, temperature, guidance } => {
            let (x, y) = (cli::eval_grid::parse_axis(&x)?, cli::eval_grid::parse_axis(&y)?);
            let sampling = cli::policy::Sampling { temperature, guidance };
            let grid = cli::eval_grid::run_grid(&project, &policy, sampling, task.kind(), x, y, episodes)?;
            println!("policy {policy} on {}, {episodes} rollouts per cell", task.kind());
            print!("{}", cli::eval_grid::tables(&grid, task.kind()));
            if let Some(path) = out {
                let title = format!("{policy} on {}: {episodes} rollouts per target", task.kind());
                cli::eval_grid::draw(&grid, task.kind(), &title, &path)?;
                println!("\nwrote {}", path.display());
            }
            Ok(())
        }
        Command::Eval { project, policy, task, episodes, target, auto_target, record, temperature, guidance } => {
            let sampling = cli::policy::Sampling { temperature, guidance };
            let spec = cli::policy::EvalArgs { target: target.as_deref(), auto_target, record, sampling };
            print!("{}", cli::policy::eval(&project, &policy, task.kind(), episodes, &spec)?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Score { project, axis } } => {
            print!("{}", cli::reward::score(&project, axis.as_deref())?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Localize { project, model, window, compare, json } } => {
            print!("{}", cli::reward::localize(&project, model.as_deref(), window, compare.as_deref(), json)?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Paraphrases { project, model, add, json } } => {
            print!("{}", cli::paraphrase::paraphrases(&project, model.as_deref(), &add, json)?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Figure { project, model, compare, episode, out } } => {
            print!("{}", cli::reward_figure::figure(&project, model.as_deref(), &compare, episode.as_deref(), &out)?);
            Ok(())
        }
        Command::Reward { command: RewardCommand::Curve { project, episode, axis, out } } => {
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
        Command::Sim { command: SimCommand::Info { task } } => {
            print!("{}", cli::sim_info::run(task.kind())?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Sim { task, steps, demos, repeats } } => {
            print!("{}", cli::bench::sim(task.kind(), steps, demos, repeats)?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Policy { steps, episodes, export } } => {
            print!("{}", cli::bench::policy(steps, episodes, export.as_deref())?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Encoder { texts, batch, repeats, out } } => {
            print!("{}", cli::bench::encoder(&texts, batch, repeats, out.as_deref())?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Reward { epochs, export } } => {
            print!("{}", cli::bench::reward(epochs, export.as_deref())?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Serve { episodes, clients, seconds } } => {
            print!("{}", cli::bench_serve::serve(episodes, clients, seconds)?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::ServeFaults { clients, seconds, idle, kills } } => {
            print!("{}", cli::bench_serve::faults(clients, seconds, idle, kills)?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Frames { project, episodes } } => {
            print!("{}", cli::bench_frames::frames(&project, episodes)?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Gui { frames, episodes } } => {
            print!("{}", fpl_app::bench_gui::run(frames, episodes)?);
            Ok(())
        }
    }
}

fn run_workbench(project: Option<PathBuf>) -> anyhow::Result<()> {
    let startup = project.map_or(fpl_app::Startup::LastOrDefault, fpl_app::Startup::Open);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title(fpl_app::APP_NAME)
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        // The 3D views copy their image into egui's pass, which must stay single-sampled, no depth.
        multisampling: 0,
        depth_buffer: 0,
        ..Default::default()
    };
    eframe::run_native(
        fpl_app::APP_NAME,
        options,
        Box::new(move |cc| Ok(Box::new(fpl_app::WorkbenchApp::new(cc, startup)))),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
    .context("the workbench window could not be opened (is a display available? try xvfb-run)")
}
