//! `fpl bench gui`: time of an Annotate frame on the UI thread (UI build + tessellation) with two 500-step
//! episodes playing, on a bare egui context without a window, the time to open a
//! 300-episode project, the Inspect figures (`bench_inspect`) and the Steer figures (`bench_steer`).

use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use fpl_core::data::{Episode, Project, TaskKind};

use crate::WorkbenchApp;

/// Pads `ep` to `len` steps by holding its last frame (observations, actions, poses).
fn hold_to_len(mut ep: Episode, len: usize) -> Episode {
    let m = &ep.meta;
    let (d, a, b) = (m.obs_dim, m.action_dim, m.n_bodies * 7);
    while ep.meta.len < len {
        let last_obs = ep.observations[ep.observations.len() - d..].to_vec();
        let last_act = ep.actions[ep.actions.len() - a..].to_vec();
        let last_pose = ep.poses[ep.poses.len() - b..].to_vec();
        ep.observations.extend(last_obs);
        ep.actions.extend(last_act);
        ep.poses.extend(last_pose);
        ep.meta.len += 1;
    }
    ep
}

/// Builds a project of `n` episodes of `len` steps in `dir` (two scripted demos, copied).
pub fn build_project(dir: &Path, n: usize, len: usize) -> anyhow::Result<()> {
    let kind = TaskKind::BimodalSquare;
    let mut project = Project::create(dir, kind)?;
    let demos = fpl_core::sim::generate_demos(kind, 2, 11, &|_| {})?;
    let demos: Vec<Episode> = demos.into_iter().map(|e| hold_to_len(e, len)).collect();
    let episodes: Vec<Episode> = (0..n)
        .map(|i| {
            let mut e = demos[i % demos.len()].clone();
            e.meta.id = format!("ep-{i:05}");
            e
        })
        .collect();
    project.add_episodes(&episodes)?;
    project.save_scene(&fpl_core::sim::make_task(kind)?.scene())?;
    Ok(())
}

fn raw_input(t: f64) -> egui::RawInput {
    egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1600.0, 900.0))),
        time: Some(t),
        predicted_dt: 1.0 / 60.0,
        ..Default::default()
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Runs the benchmark and returns the report.
pub fn run(frames: usize, episodes: usize) -> anyhow::Result<String> {
    let dir = tempfile_dir()?;
    let start = Instant::now();
    build_project(&dir, episodes.max(2), 500).context("cannot build the benchmark project")?;
    let build_secs = start.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let loaded = crate::workspace::load_project(&dir).map_err(anyhow::Error::msg)?;
    let open_secs = t0.elapsed().as_secs_f64();
    drop(loaded);

    let ctx = egui::Context::default();
    crate::render::assume_renderer(&ctx);
    let mut app = WorkbenchApp::headless(&ctx);
    app.open_project_now(&dir, &ctx);
    let mut t = 0.0;
    let frame = |app: &mut WorkbenchApp, t: &mut f64| {
        *t += 1.0 / 60.0;
        let mut out = ctx.run_ui(raw_input(*t), |ui| app.shell_ui(ui));
        // No GPU here: the font atlas uploads are dropped on purpose.
        out.textures_delta.clear();
        let prims = ctx.tessellate(out.shapes, out.pixels_per_point);
        std::hint::black_box(prims.len());
    };
    let wait = Instant::now();
    while app.busy() || app.annotate.episodes().is_none() {
        frame(&mut app, &mut t);
        std::thread::sleep(std::time::Duration::from_millis(5));
        anyhow::ensure!(wait.elapsed().as_secs() < 30, "the pair did not load: {:?}", app.annotate.message);
    }
    let (len_a, len_b) = app.annotate.episodes().map_or((0, 0), |(a, b)| (a.meta.len, b.meta.len));
    app.annotate.timeline.playing = true;
    app.annotate.timeline.looping = true;
    for _ in 0..30 {
        frame(&mut app, &mut t);
    }
    let mut ms = Vec::with_capacity(frames);
    for _ in 0..frames {
        let s = Instant::now();
        frame(&mut app, &mut t);
        ms.push(s.elapsed().as_secs_f64() * 1000.0);
    }
    let moved = app.annotate.timeline.step();
    let gpu = match (app.workspace.as_ref().and_then(|w| w.scene.as_ref().ok()), app.annotate.episodes()) {
        (Some(scene), Some((a, b))) => renderer_cpu(scene, a, b, frames),
        _ => Err(anyhow::anyhow!("no scene or episodes")),
    };
    let gpu = match gpu {
        Ok(ms) => {
            let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
            format!(
                "Renderer CPU side of the same frame (instances of both views, upload, scene passes encoded and submitted; GPU work not waited for): mean {mean:.2} ms, p95 {:.2} ms\n",
                percentile(&ms, 0.95)
            )
        }
        Err(e) => format!("Renderer CPU side: not measured ({e})\n"),
    };
    let inspect_dir = dir.with_extension("inspect");
    build_project(&inspect_dir, 20, 500).context("cannot build the Inspect benchmark project")?;
    let mut inspect_app = WorkbenchApp::headless(&ctx);
    inspect_app.open_project_now(&inspect_dir, &ctx);
    let mut t_inspect = 0.0;
    let inspect =
        crate::bench::inspect::run(&inspect_dir, &mut inspect_app, frames, &mut |a| frame(a, &mut t_inspect))?;
    let _ = std::fs::remove_dir_all(&inspect_dir);
    let steer_dir = dir.with_extension("steer");
    build_project(&steer_dir, 20, 500).context("cannot build the Steer benchmark project")?;
    let mut steer_app = WorkbenchApp::headless(&ctx);
    let mut t_steer = 0.0;
    let steer = crate::bench::steer::run(&steer_dir, &mut steer_app, &ctx, frames, &mut |a| frame(a, &mut t_steer))?;
    drop(steer_app);
    let _ = std::fs::remove_dir_all(&steer_dir);
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(format!(
        "Annotate frame (1600x900 points, episodes of {len_a} and {len_b} steps playing at 1x, UI build + tessellation, \
         {frames} frames after 30 warm-up; playback at step {moved}):\n  \
         mean {mean:.2} ms, median {:.2} ms, p95 {:.2} ms, max {:.2} ms (goal <= 8 ms)\n\
         Open a project of {} episodes (index, scene, store, file check): {:.3} s (goal < 1 s); building it took {build_secs:.1} s\n",
        percentile(&ms, 0.5),
        percentile(&ms, 0.95),
        ms.last().copied().unwrap_or(0.0),
        episodes.max(2),
        open_secs,
    ) + &gpu
        + &inspect
        + &steer)
}

/// CPU time per frame of what the two 3D views' paint callbacks do in `prepare`, on a headless
/// device: build the instances, upload them, encode and submit both scene passes (sorted ms).
fn renderer_cpu(
    scene: &fpl_core::data::SceneDesc,
    a: &Episode,
    b: &Episode,
    frames: usize,
) -> anyhow::Result<Vec<f64>> {
    use crate::render::{OrbitCamera, RenderTarget, SceneRenderer, episode_frame};
    let (device, queue) = crate::render::headless_device()?;
    let renderer = SceneRenderer::new(&device);
    let size = [700, 560];
    let targets = [RenderTarget::new(&device, size), RenderTarget::new(&device, size)];
    let mut buffers = [renderer.view_buffers(&device), renderer.view_buffers(&device)];
    let camera = OrbitCamera::default();
    let mut ms = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = f % (a.meta.len.max(b.meta.len) + 1);
        let s = Instant::now();
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bench") });
        for (i, ep) in [a, b].into_iter().enumerate() {
            let frame = episode_frame(scene, ep, t);
            renderer.upload(&device, &queue, &mut buffers[i], &frame, &camera, 1.25);
            renderer.encode(&mut encoder, &targets[i], &buffers[i]);
        }
        queue.submit(std::iter::once(encoder.finish()));
        ms.push(s.elapsed().as_secs_f64() * 1000.0);
        // Let the software rasteriser finish outside the timed part.
        device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(10)) })
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    ms.sort_by(f64::total_cmp);
    Ok(ms)
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("fpl-bench-gui-{}", std::process::id()));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    Ok(dir)
}
