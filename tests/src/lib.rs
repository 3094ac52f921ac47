//! Shared helpers for the workspace-level end-to-end tests.

pub mod fuzz;

use std::path::Path;

use fpl_core::axes::{EmbeddingCache, TextEncoder};
use fpl_core::data::{ACCEPTANCE_SEED, Project, TaskKind};
use fpl_core::eval::experiment::confirm_axes;
use fpl_core::oracle::{Oracle, OracleConfig, annotate};
use fpl_core::sim::generate_demos;
use fpl_core::{Error, Result};

/// A project with `n_demos` demos and `n_pairs` oracle pairs (uniformly sampled, no mistakes),
/// the suggested policy axes confirmed and every needed text embedded. `extra_texts` are embedded
/// too (phrasings a test scores later). Demos and labels come from [`ACCEPTANCE_SEED`], a data
/// seed no tuning used.
pub fn labelled_project(
    dir: &Path,
    task: TaskKind,
    n_demos: usize,
    n_pairs: usize,
    extra_texts: &[&str],
) -> Result<(Project, EmbeddingCache)> {
    labelled_project_with_marks(dir, task, n_demos, n_pairs, extra_texts, 0.0)
}

/// [`labelled_project`] with `marks` of the labels on axes with an event carrying the event's
/// step (`OracleConfig::marks`); the verdicts and pairs are the same whatever `marks` is.
pub fn labelled_project_with_marks(
    dir: &Path,
    task: TaskKind,
    n_demos: usize,
    n_pairs: usize,
    extra_texts: &[&str],
    marks: f64,
) -> Result<(Project, EmbeddingCache)> {
    let mut p = Project::create(dir, task)?;
    p.set_demo_seed(Some(ACCEPTANCE_SEED))?;
    p.add_episodes(&generate_demos(task, n_demos, ACCEPTANCE_SEED, &|_| {})?)?;
    let mut oracle = Oracle::new(
        task,
        OracleConfig { single: false, mistake_rate: 0.0, seed: ACCEPTANCE_SEED, marks, descriptive: false },
    );
    let pool: Vec<String> = p.episodes().iter().map(|m| m.id.clone()).collect();
    if annotate(&p, &pool, &mut oracle, n_pairs, ACCEPTANCE_SEED)? < n_pairs {
        return Err(Error::Invalid(format!("fewer than {n_pairs} distinct pairs among {n_demos} demos")));
    }
    let enc = TextEncoder::load_default()?;
    let mut cache = confirm_axes(&p, &enc)?;
    cache.ensure(extra_texts, &enc)?;
    Ok((p, cache))
}

/// Copies the folder `from` (with everything under it) to `to`, for tests that start several
/// projects from the same demos.
pub fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let target = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &target)?;
        } else {
            std::fs::copy(e.path(), target)?;
        }
    }
    Ok(())
}
