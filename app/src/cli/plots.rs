//! The experiment's figures, drawn with plotters into PNGs: throughput per method (the paper's
//! table as bars), time to the peg per peg and method (compositionality), and where the nut
//! ended under right and left conditioning (steerability).

use std::path::Path;

use anyhow::anyhow;
use fpl_core::data::TaskKind;
use fpl_core::eval::experiment::UnitResult;
use fpl_core::methods::Method;
use fpl_core::policy::data_consts::{PEG_LEFT_XY, PEG_RIGHT_XY};
use plotters::prelude::*;

const W: u32 = 1000;
const H: u32 = 520;
const NORMAL: RGBColor = RGBColor(214, 69, 65);
const INVERTED: RGBColor = RGBColor(52, 101, 164);

/// Short method names for axis labels.
fn short(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::FilteredBc => "Filtered BC",
        Method::WeightedRegression => "Weighted Reg.",
        Method::AdvantageConditioning => "Advantage C.",
        Method::SinglePrefPairs => "Single P. (pairs)",
        Method::SinglePrefComparisons => "Single P. (comp.)",
        Method::Fpl => "FPL",
        Method::Oracle => "Oracle",
    }
}

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

fn methods_in(results: &[UnitResult], task: TaskKind) -> Vec<Method> {
    Method::TABLE.into_iter().filter(|m| results.iter().any(|r| r.task == task && r.method == *m)).collect()
}

/// Mean and standard error of `f` over the seeds of (task, method, eval).
fn stat(
    results: &[UnitResult],
    task: TaskKind,
    m: Method,
    eval: &str,
    f: &dyn Fn(&fpl_core::eval::Metrics) -> Option<f64>,
) -> Option<(f64, f64)> {
    let v: Vec<f64> = results
        .iter()
        .filter(|r| r.task == task && r.method == m)
        .filter_map(|r| r.eval(eval))
        .filter_map(|e| f(&e.metrics))
        .collect();
    fpl_core::eval::experiment::mean_se(&v)
}

fn save(path: &Path, buf: Vec<u8>) -> anyhow::Result<()> {
    let img = image::RgbImage::from_raw(W, H, buf).ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    img.save(path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

/// One series of bars: its legend, its colour, and per method (mean, standard error).
type Series<'a> = (&'a str, RGBColor, Vec<Option<(f64, f64)>>);

/// Grouped bars: per method, one bar per series.
fn bars(path: &Path, title: &str, y_label: &str, methods: &[Method], series: &[Series<'_>]) -> anyhow::Result<()> {
    let top =
        series.iter().flat_map(|s| s.2.iter().flatten()).map(|(m, e)| m + e).fold(0.0f64, f64::max).max(0.1) * 1.15;
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let n = methods.len();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..n as f64, 0f64..top)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - x.floor() - 0.5).abs() < 1e-6 && i < n { short(methods[i]).to_owned() } else { String::new() }
            })
            .y_desc(y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let k = series.len() as f64;
        let width = 0.8 / k;
        for (j, (label, colour, values)) in series.iter().enumerate() {
            let c = *colour;
            let rects = values.iter().enumerate().filter_map(|(i, v)| {
                v.map(|(m, _)| {
                    let x0 = i as f64 + 0.1 + j as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.92, m)], c.filled())
                })
            });
            chart
                .draw_series(rects)
                .map_err(|e| anyhow!("{e}"))?
                .label(*label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
            let errs = values.iter().enumerate().filter_map(|(i, v)| {
                v.map(|(m, e)| {
                    let x = i as f64 + 0.1 + (j as f64 + 0.46) * width;
                    PathElement::new(vec![(x, m - e), (x, m + e)], BLACK.stroke_width(2))
                })
            });
            chart.draw_series(errs).map_err(|e| anyhow!("{e}"))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    save(path, buf)
}

/// Where the nut ended, one panel per method: red dots under right-peg conditioning (the
/// normal evaluation), blue under left-peg conditioning (inverted); black crosses are the pegs.
fn steerability(path: &Path, results: &[UnitResult], methods: &[Method]) -> anyhow::Result<()> {
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let (title, body) = root.split_vertically(36);
        title
            .titled("Final nut position: red = right-peg target, blue = left-peg target", ("sans-serif", 20))
            .map_err(|e| anyhow!("{e}"))?;
        let cols = methods.len().clamp(1, 4);
        let rows = methods.len().div_ceil(cols).max(1);
        let panels = body.split_evenly((rows, cols));
        for (m, panel) in methods.iter().zip(panels.iter()) {
            let mut chart = ChartBuilder::on(panel)
                .caption(short(*m), ("sans-serif", 16))
                .margin(6)
                .x_label_area_size(24)
                .y_label_area_size(36)
                .build_cartesian_2d(-0.3f64..0.35, -0.25f64..0.25)
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_labels(4)
                .y_labels(5)
                .label_style(("sans-serif", 11))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (eval, colour) in [("normal", NORMAL), ("inverted", INVERTED)] {
                let pts: Vec<(f64, f64)> = results
                    .iter()
                    .filter(|r| r.task == TaskKind::BimodalSquare && r.method == *m)
                    .filter_map(|r| r.eval(eval))
                    .flat_map(|e| e.episodes.iter().map(|s| (f64::from(s.final_xy[0]), f64::from(s.final_xy[1]))))
                    .collect();
                chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.mix(0.6).filled())))
                    .map_err(|e| anyhow!("{e}"))?;
            }
            let pegs = [PEG_LEFT_XY, PEG_RIGHT_XY].map(|p| (f64::from(p[0]), f64::from(p[1])));
            chart
                .draw_series(pegs.into_iter().map(|p| Cross::new(p, 6, BLACK.stroke_width(2))))
                .map_err(|e| anyhow!("{e}"))?;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    save(path, buf)
}

/// Writes every figure the results allow; returns the file names.
pub fn write_all(out: &Path, results: &[UnitResult]) -> anyhow::Result<Vec<String>> {
    register_font();
    let mut written = Vec::new();
    let sq = TaskKind::BimodalSquare;
    let ms = methods_in(results, sq);
    if !ms.is_empty() {
        let thr =
            |eval: &str| ms.iter().map(|m| stat(results, sq, *m, eval, &|x| Some(x.throughput))).collect::<Vec<_>>();
        let series =
            [("bimodal square", NORMAL, thr("normal")), ("bimodal square inverted", INVERTED, thr("inverted"))];
        bars(
            &out.join("throughput.png"),
            "Throughput per method (mean ± s.e. over seeds)",
            "throughput",
            &ms,
            &series,
        )?;
        written.push("throughput.png".to_owned());
        // Time to the peg per peg: every rollout that ended on that peg, both evaluations.
        let t_on = |peg: &str| {
            ms.iter()
                .map(|m| {
                    let v: Vec<f64> = results
                        .iter()
                        .filter(|r| r.task == sq && r.method == *m)
                        .flat_map(|r| r.evals.iter())
                        .flat_map(|e| e.episodes.iter())
                        .filter(|s| s.peg.as_deref() == Some(peg))
                        .filter_map(|s| s.on_peg_step.map(|t| t as f64))
                        .collect();
                    fpl_core::eval::experiment::mean_se(&v)
                })
                .collect::<Vec<_>>()
        };
        let series = [("right peg", NORMAL, t_on("right")), ("left peg", INVERTED, t_on("left"))];
        bars(
            &out.join("time_to_success.png"),
            "Steps until the nut is on the peg (mean ± s.e. over rollouts)",
            "steps",
            &ms,
            &series,
        )?;
        written.push("time_to_success.png".to_owned());
        steerability(&out.join("steerability.png"), results, &ms)?;
        written.push("steerability.png".to_owned());
    }
    let re = TaskKind::ObjectRearrangement;
    let ms = methods_in(results, re);
    if !ms.is_empty() {
        let s = |f: &dyn Fn(&fpl_core::eval::Metrics) -> Option<f64>| {
            ms.iter().map(|m| stat(results, re, *m, "normal", f)).collect::<Vec<_>>()
        };
        let series = [
            ("partial", RGBColor(150, 150, 150), s(&|x| Some(x.partial))),
            ("full", INVERTED, s(&|x| Some(x.full))),
            ("strict", NORMAL, s(&|x| Some(x.strict))),
        ];
        bars(
            &out.join("rearrangement_success.png"),
            "Object Rearrangement success (mean ± s.e. over seeds)",
            "share of rollouts",
            &ms,
            &series,
        )?;
        written.push("rearrangement_success.png".to_owned());
    }
    Ok(written)
}
