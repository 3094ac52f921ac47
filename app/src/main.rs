//! `fpl`: the FPL Workbench. With no arguments it opens the workbench window; subcommands run the
//! head-less path (demos, annotation, training, evaluation, experiments, export).
#![allow(clippy::print_stdout, reason = "a command-line tool reports on stdout")]

use anyhow::Context as _;
use clap::{Parser, Subcommand};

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
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Gui) {
        Command::Gui => run_workbench(),
        Command::Version => {
            println!("fpl {}", fpl_core::VERSION);
            println!("MuJoCo {}", fpl_core::sim::mujoco_version());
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
