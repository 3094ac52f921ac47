//! Shared test fixtures: small generated projects in temp folders.
#![allow(dead_code, reason = "each test binary uses a different part of the fixtures")]

use std::path::Path;

use fpl_core::data::{Project, TaskKind};
use fpl_core::sim::{generate_demos, make_task};

/// A Bimodal Square project with `n` scripted demos in `dir`.
pub fn small_project(dir: &Path, n: usize) -> Project {
    let mut project = Project::create(dir, TaskKind::BimodalSquare).unwrap();
    let episodes = generate_demos(TaskKind::BimodalSquare, n, 7, &|_| {}).unwrap();
    project.add_episodes(&episodes).unwrap();
    project.save_scene(&make_task(TaskKind::BimodalSquare).unwrap().scene()).unwrap();
    project
}
