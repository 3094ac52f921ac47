//! The Steer part of `fpl bench gui`: an oracle-conditioned policy of the default size (briefly
//! trained: its quality does not matter here) and an untrained 2-axis heads reward model scored
//! live every 4 steps; the episode runs at 1x on the worker thread while the UI draws frames paced
//! at 60 Hz. Reports the CPU time of a frame and whether the simulation keeps real time (20 Hz).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use fpl_core::data::Project;

use crate::WorkbenchApp;
use crate::steer::Command;
use crate::views::View;

/// Reward axes and stride of the benchmark's reward model.
const REWARD_AXES: usize = 2;
const REWARD_STRIDE: usize = 4;

fn mean_p(ms: &mut [f64]) -> (f64, f64, f64, f64) {
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
    let p = |q: f64| ms.get(((ms.len().max(1) - 1) as f64 * q).round() as usize).copied().unwrap_or(0.0);
    (mean, p(0.5), p(0.95), ms.last().copied().unwrap_or(0.0))
}

/// Builds the policy and the reward model in the project in `dir`, then runs the Steer benchmark
/// with `frame` drawing one whole frame on `ctx`.
pub fn run(
    dir: &Path,
    app: &mut WorkbenchApp,
    ctx: &egui::Context,
    frames: usize,
    frame: &mut dyn FnMut(&mut WorkbenchApp),
) -> anyhow::Result<String> {
    let t0 = Instant::now();
    crate::bench::inspect::build_heads_model(dir, "bench-steer", REWARD_AXES, REWARD_STRIDE)?;
    let project = Project::open(dir)?;
    let recipe = fpl_core::methods::oracle_recipe(&project)?;
    let mut opts = fpl_core::policy::PolicyOptions::default();
    opts.train.steps = 20;
    let trained = fpl_core::policy::train_on(&project, &recipe, &opts, &mut |_| true)?;
    let build_secs = t0.elapsed().as_secs_f64();
    app.open_project_now(dir, ctx);
    app.view = View::Steer;
    let t1 = Instant::now();
    while app.steer.setup().is_none() || app.busy() {
        frame(app);
        std::thread::sleep(Duration::from_millis(2));
        anyhow::ensure!(t1.elapsed().as_secs() < 60, "the policy did not load: {:?}", app.steer.message);
    }
    let setup_secs = t1.elapsed().as_secs_f64();
    let (horizon, params) = {
        let setup = app.steer.setup().context("no setup")?;
        anyhow::ensure!(setup.reward.is_some(), "no reward model: {:?}", setup.notes);
        (setup.horizon, trained.policy.param_count())
    };
    app.steer.send(Command::Speed(1.0));
    app.steer.send(Command::Run);
    let period = Duration::from_secs_f64(1.0 / 60.0);
    for _ in 0..30 {
        let s = Instant::now();
        frame(app);
        std::thread::sleep(period.saturating_sub(s.elapsed()));
    }
    let (step0, wall0) = (app.steer.live.step, Instant::now());
    let mut ms = Vec::with_capacity(frames);
    let mut last = (step0, wall0);
    for _ in 0..frames {
        let s = Instant::now();
        frame(app);
        ms.push(s.elapsed().as_secs_f64() * 1000.0);
        let live = &app.steer.live;
        if live.end.is_some() || live.error.is_some() {
            break;
        }
        last = (live.step, Instant::now());
        std::thread::sleep(period.saturating_sub(s.elapsed()));
    }
    if let Some(e) = &app.steer.live.error {
        anyhow::bail!("the episode failed: {e}");
    }
    let steps = last.0 - step0;
    // Headroom: a new episode at the UI's fastest speed (8x = 160 steps/s) for 2 s.
    app.steer.send(Command::Reset(1));
    app.steer.send(Command::Speed(8.0));
    app.steer.send(Command::Run);
    for _ in 0..10 {
        frame(app);
        std::thread::sleep(period);
    }
    let (fast0, fast_wall) = (app.steer.live.step, Instant::now());
    let mut fast_last = (fast0, fast_wall);
    for _ in 0..120 {
        let s = Instant::now();
        frame(app);
        if app.steer.live.end.is_some() {
            break;
        }
        fast_last = (app.steer.live.step, Instant::now());
        std::thread::sleep(period.saturating_sub(s.elapsed()));
    }
    app.steer.send(Command::Pause);
    let fast_rate = (fast_last.0 - fast0) as f64 / fast_last.1.duration_since(fast_wall).as_secs_f64().max(1e-9);
    let secs = last.1.duration_since(wall0).as_secs_f64();
    let rate = steps as f64 / secs.max(1e-9);
    let target = fpl_core::sim::CONTROL_HZ;
    let n = ms.len();
    let (mean, median, p95, max) = mean_p(&mut ms);
    Ok(format!(
        "Steer frame (1600x900 points, episode running at 1x on the worker thread: policy of {params} parameters, \
         {REWARD_AXES}-axis reward model scored every {REWARD_STRIDE} steps, 3D view, target timeline, reward curves; \
         UI build + tessellation, {n} frames paced at 60 Hz after 30 warm-up):\n  \
         mean {mean:.2} ms, median {median:.2} ms, p95 {p95:.2} ms, max {max:.2} ms (goal <= 8 ms)\n\
         Simulation during those frames: {steps} control steps (from step {step0} of {horizon}) in {secs:.2} s = \
         {rate:.2} steps/s, {:.3} x real time (goal: 1.0 x at {target} Hz); at 8x (a new episode, 2 s): \
         {fast_rate:.1} steps/s = {:.2} x real time ({:.0} steps/s asked)\n\
         Policy loaded and session started (background thread): {setup_secs:.2} s; building the policy and the \
         reward model took {build_secs:.1} s\n",
        rate / target,
        fast_rate / target,
        8.0 * target
    ))
}
