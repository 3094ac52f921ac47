//! `fpl`: the FPL Workbench. With no arguments it opens the workbench window; subcommands run the
//! head-less path (demos, annotation, training, evaluation, experiments, export).
#![allow(clippy::print_stdout, reason = "a command-line tool reports on stdout")]

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Parser as _;
use fpl_app::cli::command::{Cli, Command};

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
    match cli.command.unwrap_or(Command::Gui { project: None }).run(run_workbench) {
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
