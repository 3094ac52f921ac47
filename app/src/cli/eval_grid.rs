//! `fpl eval-grid`: a policy evaluated over a grid of targets on two axes (the same evaluation
//! seeds in every cell), printed as tables of success, T1S and the nut's peg, and drawn as a heat
//! map PNG: where in target space the policy does what it is asked.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, anyhow, bail};
use fpl_core::data::{EventKind, TaskKind};
use fpl_core::eval::{self, Metrics};
use plotters::prelude::*;

/// One axis of the grid: a policy axis (or a phrasing of one) and its target values.
#[derive(Clone, Debug, PartialEq)]
pub struct GridAxis {
    pub name: String,
    pub values: Vec<f32>,
}

/// Parses "speed=-1,0,1.5".
pub fn parse_axis(text: &str) -> anyhow::Result<GridAxis> {
    let (name, values) =
        text.split_once('=').with_context(|| format!("'{text}': expected AXIS=V1,V2,... (e.g. speed=-1,0,1,2)"))?;
    let values = values
        .split(',')
        .map(|v| v.trim().parse::<f32>().map_err(|_| anyhow!("'{text}': '{}' is not a number", v.trim())))
        .collect::<anyhow::Result<Vec<f32>>>()?;
    if values.is_empty() || name.trim().is_empty() {
        bail!("'{text}': expected AXIS=V1,V2,...");
    }
    Ok(GridAxis { name: name.trim().to_owned(), values })
}

/// One cell: the paper's metrics and, over the rollouts that put the nut on a peg (either),
/// the mean step of the first time it was on one.
pub struct Cell {
    pub metrics: Metrics,
    pub first_on_peg: Option<f64>,
}

/// The grid's cells: `cells[y][x]`.
pub struct Grid {
    pub x: GridAxis,
    pub y: GridAxis,
    pub cells: Vec<Vec<Cell>>,
}

/// Evaluates `policy_id` at every (x, y) target, `episodes` rollouts each (evaluation seeds
/// 0..episodes in every cell); the other axes stay at 0.
pub fn run_grid(
    project_dir: &Path,
    policy_id: &str,
    sampling: super::policy::Sampling,
    kind: TaskKind,
    x: GridAxis,
    y: GridAxis,
    episodes: usize,
) -> anyhow::Result<Grid> {
    let project = super::policy::open_to_evaluate(project_dir, kind, episodes)?;
    project.refuse_test_split("fpl policy eval-grid (it chooses targets)")?;
    let policy = super::policy::load_at(project.root(), policy_id, sampling)?;
    let bar = super::progress_bar((x.values.len() * y.values.len() * episodes) as u64, "grid");
    let mut cells = Vec::with_capacity(y.values.len());
    for &vy in &y.values {
        let mut row = Vec::with_capacity(x.values.len());
        for &vx in &x.values {
            let text = format!("{}={vx},{}={vy}", x.name, y.name);
            let target = super::policy::resolve_target(&project, &policy, Some(&text), false, kind)?;
            let prefix = format!("{policy_id}-grid");
            let spec = eval::EvalSpec { kind, episodes, target: &target, seed_base: 0, prefix: &prefix };
            let eps = eval::evaluate(&policy, policy_id, &spec, &mut |_, _| bar.inc(1))?;
            let metas: Vec<_> = eps.iter().map(|e| e.meta.clone()).collect();
            let on: Vec<f64> = metas
                .iter()
                .filter_map(|m| m.events.iter().find(|e| e.kind == EventKind::OnPeg).map(|e| e.step as f64))
                .collect();
            let first_on_peg = (!on.is_empty()).then(|| on.iter().sum::<f64>() / on.len() as f64);
            row.push(Cell { metrics: eval::metrics(&metas), first_on_peg });
        }
        cells.push(row);
    }
    bar.finish_and_clear();
    Ok(Grid { x, y, cells })
}

/// What a table or panel shows of a cell: a value in 0..1 for the colour (None: no value) and
/// its text.
type Measure = (&'static str, fn(&Cell) -> Option<f64>, fn(f64) -> String);

/// The measures of a task: Bimodal Square, where the nut went and how soon it was on a peg;
/// Object Rearrangement, success, full placement and T1S.
fn measures(kind: TaskKind) -> Vec<Measure> {
    let share = |v: f64| format!("{v:.2}");
    let steps = |v: f64| format!("{v:.0}");
    if kind.data_task() == TaskKind::BimodalSquare {
        vec![
            (
                "nut on the right peg (share)",
                |c| Some(c.metrics.peg_right as f64 / c.metrics.episodes.max(1) as f64),
                share,
            ),
            (
                "nut on the left peg (share)",
                |c| Some(c.metrics.peg_left as f64 / c.metrics.episodes.max(1) as f64),
                share,
            ),
            ("first on a peg (mean step)", |c| c.first_on_peg, steps),
        ]
    } else {
        vec![
            ("success", |c| Some(c.metrics.success), share),
            ("both objects placed (share)", |c| Some(c.metrics.full), share),
            ("T1S (mean first-success step)", |c| c.metrics.t1s, steps),
        ]
    }
}

/// The grid as one markdown table per measure of the task.
pub fn tables(g: &Grid, kind: TaskKind) -> String {
    let mut out = String::new();
    for (title, value, text) in measures(kind) {
        let _ = write!(out, "\n{title}\n\n| {} \\ {} |", g.y.name, g.x.name);
        for v in &g.x.values {
            let _ = write!(out, " {v:+} |");
        }
        out += &format!("\n|---|{}\n", "---|".repeat(g.x.values.len()));
        for (vy, row) in g.y.values.iter().zip(&g.cells) {
            let _ = write!(out, "| {vy:+} |");
            for c in row {
                let _ = write!(out, " {} |", value(c).map_or("–".into(), text));
            }
            out.push('\n');
        }
    }
    out
}

const W: u32 = 1000;
const H: u32 = 460;

/// Colour of a value in 0..1 (white to dark blue).
fn shade(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(mix(247.0, 8.0), mix(251.0, 69.0), mix(255.0, 148.0))
}

/// Draws the task's first measure (where the nut went, or success) and its last (how soon)
/// side by side as heat maps, each cell's value written in it; for the time, darker is sooner.
pub fn draw(g: &Grid, kind: TaskKind, title: &str, path: &Path) -> anyhow::Result<()> {
    super::plots::register_font();
    let all = measures(kind);
    let (share, time) = (all[0], all[all.len() - 1]);
    let times: Vec<f64> = g.cells.iter().flatten().filter_map(time.1).collect();
    let lo = times.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = times.iter().copied().fold(0.0, f64::max);
    let colour_of = |i: usize, v: f64| {
        if i == 0 {
            v
        } else if hi > lo {
            (hi - v) / (hi - lo)
        } else {
            1.0
        }
    };
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(|e| anyhow!("{e}"))?;
        let panels = root.split_evenly((1, 2));
        let (nx, ny) = (g.x.values.len(), g.y.values.len());
        for (p, (panel, (name, value, text))) in panels.iter().zip([share, time]).enumerate() {
            let mut chart = ChartBuilder::on(panel)
                .caption(name, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(nx * 2 + 1)
                .y_labels(ny * 2 + 1)
                .x_label_formatter(&|v| label_at(*v, &g.x.values))
                .y_label_formatter(&|v| label_at(*v, &g.y.values))
                .x_desc(format!("target {} (sigma)", g.x.name))
                .y_desc(format!("target {}", g.y.name))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (j, row) in g.cells.iter().enumerate() {
                for (i, c) in row.iter().enumerate() {
                    let (x, y) = (i as f64, j as f64);
                    let v = value(c);
                    let t = v.map(|v| colour_of(p, v));
                    let fill = t.map_or(RGBColor(230, 230, 230), shade);
                    chart
                        .draw_series(std::iter::once(Rectangle::new([(x, y), (x + 1.0, y + 1.0)], fill.filled())))
                        .map_err(|e| anyhow!("{e}"))?;
                    let ink = if t.is_some_and(|t| t > 0.55) { WHITE } else { BLACK };
                    chart
                        .draw_series(std::iter::once(Text::new(
                            v.map_or("–".into(), text),
                            (x + 0.36, y + 0.55),
                            ("sans-serif", 15).into_font().color(&ink),
                        )))
                        .map_err(|e| anyhow!("{e}"))?;
                }
            }
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    let img = image::RgbImage::from_raw(W, H, buf).ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    img.save(path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

/// The tick label at `v`: the value of the cell whose centre it is, else nothing.
fn label_at(v: f64, values: &[f32]) -> String {
    let i = v.floor() as usize;
    if (v - v.floor() - 0.5).abs() < 1e-6 && i < values.len() { format!("{:+}", values[i]) } else { String::new() }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    #[test]
    fn grid_axes_parse_and_refuse() {
        assert_eq!(
            parse_axis("speed=-1, 0,2.5").unwrap(),
            GridAxis { name: "speed".into(), values: vec![-1.0, 0.0, 2.5] }
        );
        assert!(parse_axis("speed").unwrap_err().to_string().contains("AXIS=V1"));
        assert!(parse_axis("speed=1,x").unwrap_err().to_string().contains("'x' is not a number"));
    }
}
