//! `fpl bench`: its flags and the dispatch to the benchmarks.

use std::path::PathBuf;

use clap::Subcommand;

use crate::cli;
use crate::cli::args::TaskArg;

#[derive(Subcommand)]
pub enum BenchCommand {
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
    /// latency, server memory. With `--frames DATASET`: the dataset imported, each client an
    /// annotator playing its pairs' camera frames; frame latency, and the bundle sizes.
    Serve {
        #[arg(long, default_value_t = 300)]
        episodes: usize,
        #[arg(long, default_value_t = 8)]
        clients: usize,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// A dataset with cameras (robomimic file or LeRobot folder) to serve instead of a
        /// generated project.
        #[arg(long, conflicts_with = "episodes")]
        frames: Option<PathBuf>,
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

impl BenchCommand {
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self::Sim { task, steps, demos, repeats } => {
                print!("{}", cli::bench::sim(task.kind(), steps, demos, repeats)?);
                Ok(())
            }
            Self::Policy { steps, episodes, export } => {
                print!("{}", cli::bench::policy(steps, episodes, export.as_deref())?);
                Ok(())
            }
            Self::Encoder { texts, batch, repeats, out } => {
                print!("{}", cli::bench::encoder(&texts, batch, repeats, out.as_deref())?);
                Ok(())
            }
            Self::Reward { epochs, export } => {
                print!("{}", cli::bench::reward(epochs, export.as_deref())?);
                Ok(())
            }
            Self::Serve { frames: Some(dataset), clients, seconds, .. } => {
                print!("{}", cli::bench_serve_frames::frames(&dataset, clients, seconds)?);
                Ok(())
            }
            Self::Serve { episodes, clients, seconds, frames: None } => {
                print!("{}", cli::bench_serve::serve(episodes, clients, seconds)?);
                Ok(())
            }
            Self::ServeFaults { clients, seconds, idle, kills } => {
                print!("{}", cli::bench_serve::faults(clients, seconds, idle, kills)?);
                Ok(())
            }
            Self::Frames { project, episodes } => {
                print!("{}", cli::bench_frames::frames(&project, episodes)?);
                Ok(())
            }
            Self::Gui { frames, episodes } => {
                print!("{}", crate::bench::gui::run(frames, episodes)?);
                Ok(())
            }
        }
    }
}
