//! `fpl bench serve --frames DATASET`: `fpl serve` on an imported dataset with cameras, its
//! annotators playing their pairs as the page does: each side of the pair asks for its frames one
//! after another (`GET /api/frame`), every annotator at once; then they submit and take the next
//! pair. Frame latency p50 / p95 / p99, frames served per second and per annotator against what
//! playing at the recording's rate needs; beside it the other way of sending frames, a pair's
//! bundle with both episodes' frames in it (time to build one: the first frame waits for it), and
//! the size of the static bundle of every episode (`fpl export-web --frames`).

use std::path::Path;
use std::time::{Duration, Instant};

use fpl_core::data::Project;

use crate::serve::client;

/// Runs the benchmark on the dataset folder or file `dataset`; a table for BENCHMARKS.md.
pub fn frames(dataset: &Path, clients: usize, seconds: f64) -> anyhow::Result<String> {
    anyhow::ensure!(clients >= 1, "needs at least one client");
    let dir = std::env::temp_dir().join(format!("fpl-bench-frames-{}", std::process::id()));
    let root = dir.join("project");
    let format = fpl_core::dataset::detect(dataset)?;
    fpl_core::dataset::import(format, dataset, &root, &fpl_core::dataset::ImportOptions::default())?;
    let project = Project::open(&root)?;
    let first = project.episodes().first().ok_or_else(|| anyhow::anyhow!("the dataset has no episodes"))?;
    let origin = first.origin.as_ref().filter(|o| !o.cameras.is_empty());
    let origin = origin.ok_or_else(|| anyhow::anyhow!("{}: the dataset has no camera", dataset.display()))?;
    let (fps, cam) = (f64::from(origin.fps), &origin.cameras[0]);

    // The static bundle of every episode, and a pair's bundle with its frames (the alternative).
    let t = Instant::now();
    let static_bytes = crate::bundle::export_bundle(&root, true)?.len();
    let static_s = t.elapsed().as_secs_f64();
    let mut pair_ms = Vec::new();
    for pair in project.episodes().chunks_exact(2).take(10) {
        let t = Instant::now();
        let parts = crate::bundle::BundleParts {
            name: "bench".into(),
            bundle_id: "bench".into(),
            scene: None,
            prefs: Vec::new(),
            scores: None,
            model: None,
            frames: true,
        };
        crate::bundle::write_bundle(&project, pair, parts)?;
        pair_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }

    let rendered = rendered_frame_bytes(&dir.join("rendered"))?;
    let frames_total: usize = project.episodes().iter().map(|m| m.len).sum();

    let (mut child, port, tokens) = super::bench_serve::start(&root, clients)?;
    let lens: std::collections::HashMap<String, usize> =
        project.episodes().iter().map(|m| (m.id.clone(), m.len)).collect();
    let lens = &lens;
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let t0 = Instant::now();
    let results: Vec<anyhow::Result<Vec<f64>>> = std::thread::scope(|scope| {
        let jobs: Vec<_> = tokens
            .iter()
            .enumerate()
            .map(|(c, token)| scope.spawn(move || annotate(port, c, token, lens, deadline)))
            .collect();
        jobs.into_iter().map(|j| j.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a client panicked")))).collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let _ = child.kill();
    let _ = child.wait();
    std::fs::remove_dir_all(&dir).ok();
    let mut per_annotator = Vec::new();
    let mut ms = Vec::new();
    for r in results {
        let mine = r?;
        per_annotator.push(mine.len() as f64 / wall);
        ms.extend(mine);
    }
    let q = crate::serve::load::quantile;
    let slowest = per_annotator.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(format!(
        "fpl serve, {} imported episodes ({}; camera {} of {} x {} at {fps} fps), {clients} annotators at once on \
         127.0.0.1, each playing both episodes of its pair frame by frame, {wall:.1} s\n\n\
         | figure | value |\n|---|---|\n\
         | frames served | {} ({:.0}/s) |\n\
         | frame latency, p50 / p95 / p99 ms | {:.2} / {:.2} / {:.2} |\n\
         | frames/s of the slowest annotator (playing both episodes at the recording's rate needs {:.0}) | {:.0} |\n\
         | the alternative: a pair's bundle with both episodes' frames, time to build (first frame waits for it), median ms | {:.1} |\n\
         | static bundle of every episode with frames (`fpl export-web --frames`), MB / time to write, s | {:.1} / {:.1} |\n\
         | the same bundle's frames if they were 84 x 84 renders of our Bimodal Square scene ({rendered:.0} bytes each at its settings), MB | {:.1} |\n",
        project.episodes().len(),
        format.name(),
        cam.name,
        cam.width,
        cam.height,
        ms.len(),
        ms.len() as f64 / wall,
        q(&mut ms, 0.5),
        q(&mut ms, 0.95),
        q(&mut ms, 0.99),
        2.0 * fps,
        slowest,
        q(&mut pair_ms, 0.5),
        static_bytes as f64 / 1e6,
        static_s,
        frames_total as f64 * rendered / 1e6,
    ))
}

/// One annotator until `deadline`: its pair's two episodes played side by side (one frame
/// request per side at a time, both sides at once), then a submission and the next pair. The
/// latency of every frame, ms.
fn annotate(
    port: u16,
    c: usize,
    token: &str,
    lens: &std::collections::HashMap<String, usize>,
    deadline: Instant,
) -> anyhow::Result<Vec<f64>> {
    let mut ms = Vec::new();
    for i in 0.. {
        let (status, v) = client::json(port, "GET", "/api/next", Some(token), "")?;
        anyhow::ensure!(status == 200, "next: {status} {v}");
        let Some((a, b)) = client::pair_of(&v) else { break };
        let sides: Vec<anyhow::Result<(Vec<f64>, bool)>> = std::thread::scope(|scope| {
            let jobs: Vec<_> = [&a, &b]
                .map(|id| scope.spawn(move || play(port, token, id, lens.get(id).copied().unwrap_or(0), deadline)))
                .into();
            jobs.into_iter().map(|j| j.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a side panicked")))).collect()
        });
        let mut done = true;
        for s in sides {
            let (side, whole) = s?;
            ms.extend(side);
            done &= whole;
        }
        if !done {
            break;
        }
        let body = client::submission(&format!("bench-{c}-{i}"), &a, &b, "smooth", "A");
        let (status, v) = client::json(port, "POST", "/api/submit", Some(token), &body)?;
        anyhow::ensure!(status == 200, "submit: {status} {v}");
    }
    Ok(ms)
}

/// Frames 0 to `len` (the final observation's) of episode `id`, or until `deadline`; their
/// latencies and whether the episode was played to its end.
fn play(port: u16, token: &str, id: &str, len: usize, deadline: Instant) -> anyhow::Result<(Vec<f64>, bool)> {
    let mut ms = Vec::new();
    for t in 0..=len {
        if Instant::now() >= deadline {
            return Ok((ms, false));
        }
        let start = Instant::now();
        let (status, body) = client::request(port, "GET", &format!("/api/frame?episode={id}&t={t}"), Some(token), "")?;
        ms.push(start.elapsed().as_secs_f64() * 1e3);
        anyhow::ensure!(status == 200, "frame {t} of {id}: {status} {}", String::from_utf8_lossy(&body));
    }
    Ok((ms, true))
}

/// Mean JPEG bytes of an 84 x 84 frame of our own renderer's Bimodal Square scene (every step of
/// one generated demo) at the static bundle's settings: a less uniform picture than the dataset
/// fixture's flat colours and gradients.
fn rendered_frame_bytes(dir: &Path) -> anyhow::Result<f64> {
    use crate::render::{OrbitCamera, SceneRenderer, episode_frame, headless_device, render_to_image};
    super::demos::run(fpl_core::data::TaskKind::BimodalSquare, 1, 0, dir, true)?;
    let project = Project::open(dir)?;
    let scene = project.scene()?;
    let meta = project.episodes().first().ok_or_else(|| anyhow::anyhow!("no demo was generated"))?;
    let episode = project.load_episode(&meta.id)?;
    let (device, queue) = headless_device()?;
    let renderer = SceneRenderer::new(&device);
    let mut bytes = 0usize;
    for t in 0..=meta.len {
        let img = render_to_image(
            &device,
            &queue,
            &renderer,
            &episode_frame(&scene, &episode, t),
            &OrbitCamera::default(),
            [84, 84],
        )?;
        let rgb = image::DynamicImage::ImageRgba8(img).to_rgb8();
        let frame = fpl_core::dataset::frames::Frame { width: rgb.width(), height: rgb.height(), rgb: rgb.into_raw() };
        bytes += frame.to_jpeg(crate::frames::BUNDLE_SIDE, crate::frames::BUNDLE_QUALITY)?.len();
    }
    Ok(bytes as f64 / (meta.len + 1) as f64)
}
