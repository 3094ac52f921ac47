//! `fpl-app`: the FPL Workbench (egui/eframe on wgpu) and the pieces of the `fpl` command line.

pub mod app;
pub mod cli;
pub mod render;
pub mod views;

pub use app::WorkbenchApp;

/// The window title and the eframe storage key.
pub const APP_NAME: &str = "FPL Workbench";
