//! `fpl`: the FPL Workbench. With no arguments it opens the workbench window; subcommands run the
//! head-less path (demos, annotation, training, evaluation, experiments, export).
#![allow(clippy::print_stdout, reason = "a command-line tool reports on stdout")]

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use fpl_app::cli;

#[derive(Parser)]
#[command(name = "fpl", version, about = "Freeform Preference Learning workbench")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the workbench window (the default when no subcommand is given).
    Gui,
    /// Print the fpl version and the MuJoCo library version linked at run time.
    Version,
    /// Generate a task's scripted demo dataset into a project folder.
    Demos {
        /// bimodal-square or object-rearrangement.
        #[arg(long)]
        task: String,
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
enum SimCommand {
    /// Dimensions, horizon and oracle axes of a task.
    Info {
        #[arg(long)]
        task: String,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Env steps/s vs a bare `mj_step` loop on the same model, and demo generation time.
    Sim {
        #[arg(long, default_value = "bimodal-square")]
        task: String,
        #[arg(long, default_value_t = 4000)]
        steps: usize,
        /// Demos to generate for the wall-time figure (0 skips it).
        #[arg(long, default_value_t = 200)]
        demos: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line per cause, no backtrace: these are messages for the user.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command.unwrap_or(Command::Gui) {
        Command::Gui => run_workbench(),
        Command::Version => {
            println!("fpl {}", fpl_core::VERSION);
            println!("MuJoCo {}", fpl_core::sim::mujoco_version());
            Ok(())
        }
        Command::Demos { task, n, seed, project, force } => {
            print!("{}", cli::demos::run(&task, n, seed, &project, force)?);
            Ok(())
        }
        Command::Sim { command: SimCommand::Info { task } } => {
            print!("{}", cli::sim_info::run(&task)?);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Sim { task, steps, demos, repeats } } => {
            print!("{}", cli::bench::sim(&task, steps, demos, repeats)?);
            Ok(())
        }
    }
}

fn run_workbench() -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1280.0, 800.0]).with_title(fpl_app::APP_NAME),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(fpl_app::APP_NAME, options, Box::new(|cc| Ok(Box::new(fpl_app::WorkbenchApp::new(cc)))))
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("the workbench window could not be opened (is a display available? try xvfb-run)")
}
