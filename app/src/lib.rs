//! `fpl-app`: the FPL Workbench (egui/eframe on wgpu) and the pieces of the `fpl` command line.

pub mod annotate;
pub mod app;
pub mod bench_gui;
pub mod bench_inspect;
pub mod bench_steer;
pub mod cli;
pub mod inspect;
pub mod jobs;
pub mod render;
pub mod steer;
pub mod store_worker;
pub mod synonyms;
pub mod training;
pub mod views;
pub mod workspace;

pub use app::{Startup, WorkbenchApp, default_project_dir};

/// The window title and the eframe storage key.
pub const APP_NAME: &str = "FPL Workbench";
