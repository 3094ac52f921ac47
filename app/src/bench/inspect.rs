//! The Inspect part of `fpl bench gui`: a heads-mode reward model with 10 axes (untrained, real
//! network, scored by the model itself at stride 1, so curves have one value per step) on
//! 500-step episodes; then the time of an Inspect frame with both episodes' 10 curves drawn and
//! the cursor playing, the time until a newly picked pair's curves are on screen, and the time to
//! load a model with every episode's curves in the background.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use fpl_core::data::Project;
use fpl_core::reward::folder::{save, score_all};
use fpl_core::reward::{Conditioning, NetConfig, RewardConfig, RewardModel, RewardStats, Sequences};

use crate::WorkbenchApp;
use crate::views::View;

/// Axes of the benchmark model.
pub const AXES: usize = 10;

/// Builds and saves the benchmark model (current model of the project in `dir`).
pub fn build_model(dir: &Path) -> anyhow::Result<()> {
    build_heads_model(dir, "bench-heads", AXES, 1)
}

/// Builds and saves an untrained heads-mode model `name` with `n_axes` axes scored every `stride`
/// steps as the current model of the project in `dir`.
pub fn build_heads_model(dir: &Path, name: &str, n_axes: usize, stride: usize) -> anyhow::Result<()> {
    let project = Project::open(dir)?;
    let seqs = Sequences::load(&project, stride, None)?;
    let axes: Vec<String> = (0..n_axes).map(|i| format!("axis {i}")).collect();
    let config = RewardConfig {
        net: NetConfig {
            obs_dim: seqs.width(),
            d_model: 32,
            n_layers: 1,
            n_heads: 4,
            d_ff: 64,
            conditioning: Conditioning::Heads,
            n_axes,
            text_dim: fpl_core::axes::EMBED_DIM,
            window: Some(64),
            position: fpl_core::reward::Position::default(),
            axis_token: true,
        },
        stride,
        axes: axes.clone(),
        obs_mean: seqs.mean.clone(),
        obs_std: seqs.std.clone(),
        axis_embeddings: Vec::new(),
    };
    let model = RewardModel::new(config, 3)?;
    let (scores, ms, curves) = score_all(&model, &seqs, &HashMap::new())?;
    let stats = RewardStats {
        axes,
        mu: ms[0].clone(),
        sigma: ms[1].clone(),
        data_hash: String::new(),
        mode: "heads".into(),
        best_epoch: 0,
        val_acc: vec![None; n_axes],
        n_train_pairs: 0,
        n_val_pairs: 0,
        trained_unix_ms: 0,
        seed: 0,
        ties: false,
        refit: false,
        keep_last: false,
    };
    save(dir, name, &model, &stats, &scores, &curves)?;
    Ok(())
}

fn mean_p95(ms: &mut [f64]) -> (f64, f64, f64) {
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
    let p = |q: f64| ms.get(((ms.len().max(1) - 1) as f64 * q).round() as usize).copied().unwrap_or(0.0);
    (mean, p(0.95), ms.last().copied().unwrap_or(0.0))
}

/// Runs the Inspect benchmark on the project in `dir` with `frame` drawing one whole frame.
pub fn run(
    dir: &Path,
    app: &mut WorkbenchApp,
    frames: usize,
    frame: &mut dyn FnMut(&mut WorkbenchApp),
) -> anyhow::Result<String> {
    let t0 = Instant::now();
    build_model(dir)?;
    let build_secs = t0.elapsed().as_secs_f64();
    // The Annotate view takes its pair only while it is shown: let it finish first.
    while app.busy() {
        frame(app);
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    app.view = View::Inspect;
    let ids: Vec<String> =
        app.workspace.as_ref().map(|w| w.project.episodes().iter().map(|m| m.id.clone()).collect()).unwrap_or_default();
    anyhow::ensure!(ids.len() >= 4, "the benchmark needs at least 4 episodes");
    let t1 = Instant::now();
    {
        let Some(ws) = app.workspace.as_ref() else { anyhow::bail!("no project open") };
        app.inspect.reload_model(ws, &egui::Context::default());
    }
    while app.inspect.model().is_none() || app.busy() {
        frame(app);
        std::thread::sleep(std::time::Duration::from_millis(2));
        anyhow::ensure!(
            t1.elapsed().as_secs() < 120,
            "the model did not load (loaded: {}, inspect loading: {}, annotate loading: {}, jobs: {}): {:?}",
            app.inspect.model().is_some(),
            app.inspect.is_loading(),
            app.annotate.is_loading(),
            app.jobs.busy(),
            app.inspect.message
        );
    }
    let load_secs = t1.elapsed().as_secs_f64();
    let points: usize = app
        .inspect
        .ids()
        .iter()
        .filter_map(|id| app.inspect.model().and_then(|m| m.curves.get(id)))
        .flatten()
        .map(Vec::len)
        .sum();
    app.inspect.timeline.playing = true;
    app.inspect.timeline.looping = true;
    for _ in 0..30 {
        frame(app);
    }
    let mut ms = Vec::with_capacity(frames);
    for _ in 0..frames {
        let s = Instant::now();
        frame(app);
        ms.push(s.elapsed().as_secs_f64() * 1000.0);
    }
    let plots = app.inspect.plot_areas().len();
    // A new pair: the curves come from the model's cache, so they are drawn in the next frame.
    let mut switch_ms = Vec::new();
    for k in 0..10 {
        let (a, b) = (ids[(2 * k + 2) % ids.len()].clone(), ids[(2 * k + 3) % ids.len()].clone());
        let s = Instant::now();
        if let Some(ws) = app.workspace.as_ref() {
            app.inspect.set_episodes(ws, Some(a), Some(b), &egui::Context::default());
        }
        frame(app);
        anyhow::ensure!(app.inspect.plot_areas().len() == AXES, "the new pair's curves were not drawn");
        switch_ms.push(s.elapsed().as_secs_f64() * 1000.0);
        while app.busy() {
            frame(app);
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
    }
    let (mean, p95, max) = mean_p95(&mut ms);
    let (s_mean, s_p95, s_max) = mean_p95(&mut switch_ms);
    Ok(format!(
        "Inspect frame (1600x900 points, {AXES} axes x 2 episodes of 500 steps, {points} curve points, {plots} plots, \
         cursor playing, UI build + tessellation, {frames} frames after 30 warm-up):\n  \
         mean {mean:.2} ms, p95 {p95:.2} ms, max {max:.2} ms (goal <= 8 ms)\n\
         New pair picked -> its curves drawn (set the episodes + one frame; curves from the in-memory cache; 10 picks): \
         mean {s_mean:.2} ms, p95 {s_p95:.2} ms, max {s_max:.2} ms (goal < 100 ms)\n\
         Model change -> every episode's curves in memory (background thread: load and check the model, read its curves, \
         localization over the project; {} episodes): {load_secs:.2} s; building and scoring the benchmark model took {build_secs:.1} s\n",
        ids.len()
    ))
}
