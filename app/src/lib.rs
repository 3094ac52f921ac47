//! `fpl-app`: the FPL Workbench (egui/eframe on wgpu) and the pieces of the `fpl` command line.
//!
//! With the default `native` feature this is the whole desktop workbench. Without it (the web
//! build, `wasm/`), only the parts the browser shares are compiled: the Annotate and Inspect views,
//! the 3D renderer, the project bundle ([`bundle`]) and the in-memory preference store.

pub mod annotate;
#[cfg(feature = "native")]
pub mod app;
pub mod background;
#[cfg(feature = "native")]
pub mod bench;
pub mod bundle;
#[cfg(feature = "native")]
pub mod cli;
#[cfg(feature = "native")]
pub mod data;
pub mod frames;
#[cfg(feature = "native")]
pub mod import_child;
pub mod inspect;
#[cfg(feature = "native")]
pub mod jobs;
pub mod media;
pub mod render;
#[cfg(feature = "native")]
pub mod serve;
#[cfg(feature = "native")]
pub mod steer;
pub mod store_worker;
pub mod synonyms;
#[cfg(feature = "native")]
pub mod train;
pub mod views;
pub mod workspace;

#[cfg(feature = "native")]
pub use app::{Startup, WorkbenchApp, default_project_dir};

/// The window title and the eframe storage key.
pub const APP_NAME: &str = "FPL Workbench";
