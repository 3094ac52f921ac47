//! The head-less `fpl` subcommands, one file each.

pub mod annotate;
pub mod args;
pub mod axes;
pub mod bench;
pub mod bench_frames;
pub mod bench_serve;
pub mod bench_serve_frames;
pub mod command;
pub mod demos;
pub mod eval_grid;
pub mod experiment;
pub mod export_rrd;
pub mod export_web;
pub mod import;
pub mod iterate;
pub mod paraphrase;
pub mod plots;
pub mod policy;
pub mod prefs;
pub mod reward;
pub mod reward_figure;
pub mod serve;
pub mod sim_info;

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar on stderr with the workbench's style.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    let style = ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed_precise} (eta {eta})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(what.to_owned());
    bar
}
