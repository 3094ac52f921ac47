//! `fpl bench frames`: how long a camera frame of an imported episode takes to reach the views
//! (`fpl_core::dataset::frames::FrameSource`, what the episode view reads): opening the source,
//! then per frame while playing forward, scrubbing to random steps and stepping back.

use std::path::Path;
use std::time::Instant;

use fpl_core::data::Project;
use fpl_core::dataset::frames::FrameSource;

/// Median, 95th percentile and largest of `v` (ms).
fn spread(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    (at(0.5), at(0.95), v.last().copied().unwrap_or(0.0))
}

/// Times `episodes` episodes' first camera; the rows of a markdown table, one per kind of read.
pub fn frames(project_dir: &Path, episodes: usize) -> anyhow::Result<String> {
    let project = Project::open(project_dir)?;
    let metas: Vec<_> = project
        .episodes()
        .iter()
        .filter(|m| m.origin.as_ref().is_some_and(|o| !o.cameras.is_empty()))
        .take(episodes)
        .collect();
    anyhow::ensure!(!metas.is_empty(), "{}: no episode has camera frames", project_dir.display());
    let (mut open, mut forward, mut scrub, mut back) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut rng = fpl_core::rng::Rng::new(0);
    let mut frames = 0usize;
    for m in &metas {
        let Some(origin) = m.origin.as_ref() else { continue };
        let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let mut source = FrameSource::open(origin, &origin.cameras[0], m.len)?;
        open.push(ms(t));
        for s in 0..m.len {
            let t = Instant::now();
            frames += source.frame(s)?.rgb.len().min(1);
            forward.push(ms(t));
        }
        // A fresh source, so the cache of the forward pass does not answer.
        let mut source = FrameSource::open(origin, &origin.cameras[0], m.len)?;
        for _ in 0..m.len {
            let s = rng.below(m.len);
            let t = Instant::now();
            source.frame(s)?;
            scrub.push(ms(t));
        }
        let mut source = FrameSource::open(origin, &origin.cameras[0], m.len)?;
        for s in (0..m.len).rev() {
            let t = Instant::now();
            source.frame(s)?;
            back.push(ms(t));
        }
    }
    let camera = metas[0].origin.as_ref().map(|o| o.cameras[0].clone());
    let (w, h, file) = camera.map_or((0, 0, String::new()), |c| (c.width, c.height, c.file));
    let video = Path::new(&file).extension().is_some_and(|e| e.eq_ignore_ascii_case("mp4"));
    let kind = if video { "video (FFmpeg)" } else { "HDF5 frames" };
    let mut out = format!(
        "{} episodes of {}, camera {w}x{h}, {kind}; {frames} frames played forward\n\n",
        metas.len(),
        project_dir.display()
    );
    out += "| read | median ms | p95 ms | max ms |\n|---|---|---|---|\n";
    for (name, v) in [
        ("open the camera's source", &mut open),
        ("next frame, playing forward", &mut forward),
        ("random step (scrubbing)", &mut scrub),
        ("previous frame, stepping back", &mut back),
    ] {
        let (med, p95, max) = spread(v);
        out += &format!("| {name} | {med:.2} | {p95:.2} | {max:.2} |\n");
    }
    Ok(out)
}
