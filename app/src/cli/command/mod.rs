//! The command line: clap's definitions of every subcommand (each group in its own file) and
//! their dispatch to the files of cli/ that do the work. main.rs only parses and calls
//! [`Command::run`].
#![allow(clippy::print_stdout, reason = "a command-line tool reports on stdout")]

mod bench;
mod policy;
mod reward;
mod serve;

pub use bench::BenchCommand;
pub use policy::PolicyCommand;
pub use reward::{RewardCommand, RewardTrainArgs};
pub use serve::{ServeArgs, ServeCommand};

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::cli;
use crate::cli::args::{DatasetArg, FormatArg, TaskArg};

#[derive(Parser)]
#[command(name = "fpl", version, about = "Freeform Preference Learning workbench")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand)]
pub enum Command {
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
        /// Put the imported episodes' camera frames in (JPEG, at most 96 pixels on a side), so the
        /// page without a server shows them; the bundle's size is printed.
        #[arg(long)]
        frames: bool,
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
        /// The dataset's format (default: detected; an HDF5 file is robomimic, a folder holding
        /// meta/info.json is LeRobot).
        #[arg(long, value_enum)]
        from: Option<DatasetArg>,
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
        /// Also type descriptive sentences (ten wordings per axis instead of three or four) and
        /// confirm the policy axes as the annotator groups them (MiniLM's suggestions cannot).
        #[arg(long)]
        descriptive: bool,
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
        #[command(flatten)]
        at: cli::policy::PolicyAt,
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
        #[command(flatten)]
        sampling: cli::policy::Sampling,
    },
    /// Evaluate a policy in the simulator at a target and print the paper's metrics.
    Eval {
        #[command(flatten)]
        at: cli::policy::PolicyAt,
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
        #[command(flatten)]
        sampling: cli::policy::Sampling,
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

#[derive(Subcommand)]
pub enum PrefsCommand {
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
pub enum SimCommand {
    /// Dimensions, horizon and oracle axes of a task.
    Info {
        #[arg(long, value_enum)]
        task: TaskArg,
    },
}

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

/// The command-line reference (docs/cli.md): `fpl --help` and every subcommand's long help,
/// generated from these definitions (a test checks that the file is not stale).
pub fn reference() -> String {
    use clap::CommandFactory as _;
    fn walk(cmd: &mut clap::Command, path: &str, out: &mut String) {
        let help = cmd.render_long_help().to_string();
        let help: Vec<&str> = help.lines().map(str::trim_end).collect();
        *out += &format!("## `{path}`\n\n```text\n{}\n```\n\n", help.join("\n").trim_end());
        for sub in cmd.get_subcommands_mut() {
            if sub.get_name() != "help" {
                let name = format!("{path} {}", sub.get_name());
                walk(sub, &name, out);
            }
        }
    }
    let mut cmd = Cli::command().term_width(100);
    cmd.build();
    let mut out = String::from(
        "# The `fpl` command line\n\nGenerated from the command's definitions (`fpl_app::cli::command::reference`); \
         `app/tests/cli_docs.rs` fails when this file is stale, and `UPDATE_DOCS=1 cargo test -p fpl-app --test \
         cli_docs` rewrites it.\n\n",
    );
    walk(&mut cmd, "fpl", &mut out);
    out
}

impl Command {
    /// Runs the command; `workbench` opens the window (`fpl gui`, the binary's own).
    pub fn run(self, workbench: impl FnOnce(Option<PathBuf>) -> anyhow::Result<()>) -> anyhow::Result<()> {
        match self {
            Command::Gui { project } => workbench(project),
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
                let format = match from {
                    Some(f) => f.format(),
                    None => fpl_core::dataset::detect(&source)?,
                };
                print!("{}", cli::import::run(format, &source, &project, &options)?);
                Ok(())
            }
            Command::Demos { task, n, seed, project, force, discard_labels, mix } => {
                print!("{}", cli::demos::run_with(task.kind(), n, seed, &project, force, discard_labels, mix.mix())?);
                Ok(())
            }
            Command::Annotate { oracle, pairs, project, single, mistake_rate, seed, uncertain, marks, descriptive } => {
                if !oracle {
                    anyhow::bail!(
                        "interactive annotation happens in the workbench (run `fpl`); pass --oracle to label with the simulated annotator"
                    );
                }
                let args = cli::annotate::AnnotateArgs {
                    project: &project,
                    pairs,
                    single,
                    mistake_rate,
                    seed,
                    uncertain,
                    marks,
                    descriptive,
                };
                print!("{}", cli::annotate::run(&args)?);
                Ok(())
            }
            Command::Serve { command, args } => serve::run(command, args),
            Command::Axes { project, confirm, threshold } => {
                print!("{}", cli::axes::run(&project, confirm, threshold)?);
                Ok(())
            }
            Command::ExportWeb { project, out, frames } => {
                print!("{}", cli::export_web::run(&project, out.as_deref(), frames)?);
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
            Command::Reward { command } => command.run(),
            Command::Policy { command } => command.run(),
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
            Command::EvalGrid {
                at: cli::policy::PolicyAt { project, policy, task },
                x,
                y,
                episodes,
                out,
                sampling,
            } => {
                let (x, y) = (cli::eval_grid::parse_axis(&x)?, cli::eval_grid::parse_axis(&y)?);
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
            Command::Eval {
                at: cli::policy::PolicyAt { project, policy, task },
                episodes,
                target,
                auto_target,
                record,
                sampling,
            } => {
                let spec = cli::policy::EvalArgs { target: target.as_deref(), auto_target, record, sampling };
                print!("{}", cli::policy::eval(&project, &policy, task.kind(), episodes, &spec)?);
                Ok(())
            }
            Command::Sim { command: SimCommand::Info { task } } => {
                print!("{}", cli::sim_info::run(task.kind())?);
                Ok(())
            }
            Command::Bench { command } => command.run(),
        }
    }
}
