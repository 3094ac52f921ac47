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

/// Steps the harness until the app has no background work left (project open, pair load, store
/// writes), then a few frames more. Fails after 60 s.
pub fn settle(harness: &mut egui_kittest::Harness<'_, fpl_app::WorkbenchApp>) {
    let start = std::time::Instant::now();
    loop {
        harness.step();
        if !harness.state().busy() {
            break;
        }
        assert!(start.elapsed().as_secs() < 60, "the app stayed busy for a minute");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    harness.run_steps(3);
}

/// A harness on the whole workbench (no GPU: 3D views draw placeholders) with `dir` open.
pub fn workbench_with_project(dir: &Path) -> egui_kittest::Harness<'static, fpl_app::WorkbenchApp> {
    let mut harness = egui_kittest::Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_eframe(|cc| fpl_app::WorkbenchApp::fresh(cc));
    let ctx = harness.ctx.clone();
    harness.state_mut().open_project(dir, &ctx);
    settle(&mut harness);
    harness
}

/// A Bimodal Square project in `dir` with 10 demos, 12 oracle-labelled pairs and confirmed policy
/// axes; with `train`, also a small text-conditioned reward model (3 epochs, stride 16).
pub fn labelled_project(dir: &Path, train: bool) {
    use fpl_app::cli::args::ModeArg;
    use fpl_app::cli::{annotate, axes, demos, reward};
    demos::run(TaskKind::BimodalSquare, 10, 5, dir, false).unwrap();
    annotate::run(&annotate::AnnotateArgs {
        project: dir,
        pairs: 12,
        single: false,
        mistake_rate: 0.0,
        seed: 1,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    })
    .unwrap();
    axes::run(dir, true, None).unwrap();
    if train {
        let opts = fpl_core::reward::RewardOptions { epochs: 3, stride: 16, ..Default::default() };
        reward::train(dir, ModeArg::Text, &opts).unwrap();
    }
}

/// A labelled project with a reward model and a small oracle-conditioned policy (200 steps) in
/// `dir`; returns the policy's id.
pub fn steer_project(dir: &Path) -> String {
    labelled_project(dir, true);
    let project = Project::open(dir).unwrap();
    let mut opts = fpl_core::policy::PolicyOptions::default();
    opts.train.steps = 200;
    opts.width = 64;
    opts.ctx_width = 32;
    let recipe = fpl_core::methods::recipe(&project, fpl_core::methods::Method::Oracle).unwrap();
    fpl_core::policy::train_on(&project, &recipe, &opts, &mut |_| true).unwrap().id
}

/// The dataset fixtures of tests/fixtures/write_datasets.py (robomimic HDF5 by h5py, LeRobot
/// v3.0 with AV1 video by pyarrow and the ffmpeg CLI, ...), written once per test binary into
/// target/ with the Python environment scripts/setup.sh makes.
pub fn dataset_fixtures() -> &'static Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let py = fpl_core::paths::cache_dir().join("py").join("bin").join("python");
        assert!(py.is_file(), "{} is missing: run scripts/setup.sh", py.display());
        let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("app-dataset-fixtures");
        let _ = std::fs::remove_dir_all(&dir);
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/write_datasets.py");
        let out = std::process::Command::new(py).arg(&script).arg(&dir).output().unwrap();
        assert!(out.status.success(), "{}: {}", script.display(), String::from_utf8_lossy(&out.stderr));
        dir
    })
}
