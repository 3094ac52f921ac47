//! `fpl reward figure`: the paper's reward-analysis figure made from a project: one episode, the
//! per-step reward g of each of the model's axes with the episode's events marked, and below it,
//! on the same steps, the curve of another model (a single-preference model) over the same episode.

use std::path::Path;

use anyhow::{Context as _, anyhow};
use fpl_core::data::{EventKind, Project};
use plotters::prelude::*;

use crate::inspect::ModelCurves;

const W: u32 = 1100;
const H: u32 = 720;
const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 69, 65),
    RGBColor(52, 101, 164),
    RGBColor(78, 154, 6),
    RGBColor(245, 121, 0),
    RGBColor(117, 80, 123),
    RGBColor(193, 125, 17),
];

/// The first episode where both objects (or the nut) reached their place: it has every event.
fn representative(project: &Project) -> Option<String> {
    let placed = |m: &fpl_core::data::EpisodeMeta| {
        m.events.iter().filter(|e| matches!(e.kind, EventKind::EnteredTarget | EventKind::OnPeg)).count()
    };
    let most = project.episodes().iter().map(placed).max()?;
    project.episodes().iter().find(|m| placed(m) == most).map(|m| m.id.clone())
}

/// (step, g) of axis `axis` of `model` on `episode`.
fn series(model: &ModelCurves, episode: &str, len: usize, axis: usize) -> Vec<(f64, f64)> {
    let steps = fpl_core::reward::token_steps(len, model.stride());
    let g = model.curves.get(episode).and_then(|c| c.get(axis)).cloned().unwrap_or_default();
    steps.iter().zip(&g).map(|(&s, &v)| (s as f64, f64::from(v))).collect()
}

/// Draws the figure into `out` (PNG); `compare` as `fpl reward localize --compare` takes it.
pub fn figure(
    project_dir: &Path,
    model: Option<&str>,
    compare: &str,
    episode: Option<&str>,
    out: &Path,
) -> anyhow::Result<String> {
    super::plots::register_font();
    let project = Project::open(project_dir)?;
    let m = crate::inspect::load_model(&project, model).map_err(anyhow::Error::msg)?;
    let other = super::reward::compare_model(&project, compare)?;
    let id = match episode {
        Some(e) => e.to_owned(),
        None => representative(&project).context("the project has no episodes")?,
    };
    let meta = project.episode_meta(&id).with_context(|| format!("no episode '{id}' in {}", project_dir.display()))?;
    let len = meta.len;
    let lines: Vec<Vec<(f64, f64)>> = (0..m.axes().len()).map(|a| series(&m, &id, len, a)).collect();
    let below = series(&other, &id, len, 0);
    if lines.iter().all(Vec::is_empty) || below.is_empty() {
        anyhow::bail!("no curves for episode '{id}' in model {} or {}", m.name(), other.name());
    }
    let range = |v: &[Vec<(f64, f64)>]| {
        let hi = v.iter().flatten().map(|p| p.1.abs()).fold(1e-6, f64::max) * 1.1;
        -hi..hi
    };
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let title = format!("{id} ({}): per-step reward g by axis, events marked", meta.mode);
        let root = root.titled(&title, ("sans-serif", 20)).map_err(|e| anyhow!("{e}"))?;
        let (top, bottom) = root.split_vertically(H * 3 / 5);
        let x = 0f64..len as f64;
        let panels = [
            (top, format!("FPL: {}", m.name()), lines.clone(), m.axes().to_vec()),
            (
                bottom,
                format!("{} (axes: {})", other.name(), other.axes().join(", ")),
                vec![below],
                vec![other.axes().first().cloned().unwrap_or_default()],
            ),
        ];
        for (area, caption, curves, names) in panels {
            let mut chart = ChartBuilder::on(&area)
                .caption(caption, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(34)
                .y_label_area_size(60)
                .build_cartesian_2d(x.clone(), range(&curves))
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .light_line_style(WHITE)
                .x_desc("step")
                .y_desc("g")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            let (lo, hi) = (range(&curves).start, range(&curves).end);
            for (k, e) in meta.events.iter().enumerate() {
                let colour = match e.kind {
                    EventKind::EnteredTarget | EventKind::OnPeg => RGBColor(40, 40, 40),
                    _ => RGBColor(170, 170, 170),
                };
                let s = e.step as f64;
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(s, lo), (s, hi)], colour.stroke_width(1))))
                    .map_err(|e| anyhow!("{e}"))?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        e.to_string(),
                        // Staggered, so that events on the same step stay readable.
                        (s + 2.0, hi * (0.94 - 0.1 * (k % 3) as f64)),
                        ("sans-serif", 11).into_font().color(&colour),
                    )))
                    .map_err(|e| anyhow!("{e}"))?;
            }
            for (i, (c, name)) in curves.iter().zip(&names).enumerate() {
                let colour = COLOURS[i % COLOURS.len()];
                chart
                    .draw_series(LineSeries::new(c.iter().copied(), colour.stroke_width(2)))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .position(SeriesLabelPosition::LowerLeft)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    let img = image::RgbImage::from_raw(W, H, buf).ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    img.save(out).map_err(|e| anyhow!("cannot write {}: {e}", out.display()))?;
    Ok(format!("wrote {} (episode {id}, {} events)\n", out.display(), meta.events.len()))
}
