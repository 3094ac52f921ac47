//! The per-axis curve plots: g_t (or its running sum, or either in sigma units) of episodes A and
//! B in two styles, the overlaid model dotted, the episodes' events as vertical markers with the
//! axis's own event drawn bold, the annotators' marks on the axis (where they said it happened) as
//! wide pale lines, the largest |g| of each curve marked, and the playback cursor, which a click or
//! drag on any plot moves.

use egui::Color32;
use egui_plot::{Legend, Line, LineStyle, MarkerShape, PlotPoint, Points, Text, VLine};

use super::InspectView;
use crate::inspect::{ModelCurves, token_steps};
use crate::workspace::Workspace;
use fpl_core::eval::localization::{matching_event, peak_step};

/// Episode A's colour (solid lines) and B's (dashed).
pub const COLOR_A: Color32 = Color32::from_rgb(70, 150, 255);
pub const COLOR_B: Color32 = Color32::from_rgb(255, 140, 40);
/// The overlaid model's colours (dotted).
const COMPARE_A: Color32 = Color32::from_rgb(90, 200, 120);
const COMPARE_B: Color32 = Color32::from_rgb(200, 110, 220);

/// How values are shown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mode {
    pub cumulative: bool,
    /// (mu, sigma) of the axis when standardised.
    pub standard: Option<(f32, f32)>,
}

/// The points of one curve: g per token at its step, or the running sum S; standardised, g / sigma
/// and (S - mu) / sigma, so a cumulative curve ends at the episode's standardised score.
pub fn series(g: &[f32], steps: &[usize], mode: Mode) -> Vec<[f64; 2]> {
    let mut sum = 0.0f64;
    g.iter()
        .zip(steps)
        .map(|(&v, &s)| {
            sum += f64::from(v);
            let y = match (mode.cumulative, mode.standard) {
                (false, None) => f64::from(v),
                (true, None) => sum,
                (false, Some((_, sd))) => f64::from(v) / f64::from(sd),
                (true, Some((mu, sd))) => (sum - f64::from(mu)) / f64::from(sd),
            };
            [s as f64, y]
        })
        .collect()
}

/// One line of a plot.
pub struct Curve {
    pub name: String,
    pub points: Vec<[f64; 2]>,
    pub color: Color32,
    pub style: LineStyle,
    /// Mark the step of the largest |g| (the localization peak).
    pub peak: Option<usize>,
}

/// A vertical event marker.
pub struct Marker {
    pub step: usize,
    pub label: String,
    pub color: Color32,
    /// The event the axis is matched to (drawn bold).
    pub matched: bool,
    /// Label row from the top (so labels of close events do not overlap).
    pub row: usize,
}

/// A mark an annotator put on the axis for a shown episode: its steps and the episode's colour.
pub struct MarkSpan {
    pub first: usize,
    pub last: usize,
    pub color: Color32,
}

fn short(e: &fpl_core::data::Event) -> String {
    use fpl_core::data::EventKind;
    match e.kind {
        EventKind::Grasped => "grasp".into(),
        EventKind::Released => "release".into(),
        EventKind::OnPeg => format!("on {} peg", e.object),
        EventKind::EnteredTarget => format!("{} placed", e.object),
    }
}

impl InspectView {
    fn mode(&self, m: &ModelCurves, axis: usize) -> Mode {
        let stats = &m.stats;
        let standard = self.standardized.then(|| (stats.mu[axis], stats.sigma[axis]));
        Mode { cumulative: self.cumulative, standard }
    }

    /// The lines of axis `axis` of model `m` for the shown episodes.
    fn model_curves(
        &self,
        ws: &Workspace,
        m: &ModelCurves,
        axis: usize,
        colors: [Color32; 2],
        dotted: bool,
    ) -> Vec<Curve> {
        let mut out = Vec::new();
        for (k, id) in self.ids().iter().enumerate() {
            let (Some(meta), Some(g)) = (ws.project.episode_meta(id), m.curves.get(id).and_then(|c| c.get(axis)))
            else {
                continue;
            };
            let steps = token_steps(meta.len, m.stride());
            let style = match (dotted, k) {
                (true, _) => LineStyle::dotted_dense(),
                (false, 0) => LineStyle::Solid,
                (false, _) => LineStyle::dashed_loose(),
            };
            let side = if k == 0 { "A" } else { "B" };
            out.push(Curve {
                name: format!("{side} {}", m.name()),
                points: series(g, &steps, self.mode(m, axis)),
                color: colors[k.min(1)],
                style,
                peak: if dotted { None } else { peak_step(g, &steps) },
            });
        }
        out
    }

    /// The event markers of the shown episodes, the ones `axis` is about flagged.
    fn markers(&self, ws: &Workspace, axis: &str) -> Vec<Marker> {
        let mut out = Vec::new();
        for (k, id) in self.ids().iter().enumerate() {
            let Some(meta) = ws.project.episode_meta(id) else { continue };
            let color = if k == 0 { COLOR_A } else { COLOR_B };
            let matched = matching_event(axis, meta);
            for (j, e) in meta.events.iter().enumerate() {
                let is = matched.as_ref().is_some_and(|m| m.step == e.step && m.object == e.object);
                out.push(Marker { step: e.step, label: short(e), color, matched: is, row: 2 * k + j % 2 });
            }
            if let Some(s) = meta.first_success_step {
                let is = matched.as_ref().is_some_and(|m| m.kind == "success");
                let row = 2 * k + meta.events.len() % 2;
                out.push(Marker { step: s, label: "success".into(), color, matched: is, row });
            }
        }
        out
    }

    /// The marks the annotators put on `axis` for the shown episodes.
    fn mark_spans(&self, ws: &Workspace, axis: &str) -> Vec<MarkSpan> {
        let mut out = Vec::new();
        for (k, id) in self.ids().iter().enumerate() {
            let color = if k == 0 { COLOR_A } else { COLOR_B };
            out.extend(ws.marks_on(id, axis).into_iter().map(|(first, last)| MarkSpan { first, last, color }));
        }
        out
    }

    pub(super) fn curves_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let Some(m) = self.model.clone() else { return };
        let compare = self.compare.clone();
        let len = self.shown_len(ws);
        let n_plots = m.axes().len() + usize::from(self.probe.is_some());
        let h = ((ui.available_height() - 8.0) / n_plots.max(1) as f32 - 24.0).max(90.0);
        self.plots.clear();
        let mut clicked = None;
        egui::ScrollArea::vertical().show(ui, |ui| {
            for (i, axis) in m.axes().iter().enumerate() {
                let mut curves = self.model_curves(ws, &m, i, [COLOR_A, COLOR_B], false);
                let mut note = String::new();
                if let Some(c) = &compare {
                    let norm = fpl_core::axes::normalize(axis);
                    match c.axes().iter().position(|a| fpl_core::axes::normalize(a) == norm) {
                        Some(j) => curves.extend(self.model_curves(ws, c, j, [COMPARE_A, COMPARE_B], true)),
                        None => note = format!(" ({} has no axis '{axis}')", c.name()),
                    }
                }
                let title = format!("{axis}{note}");
                let (markers, marks) = (self.markers(ws, axis), self.mark_spans(ws, axis));
                let id = ("fpl_inspect_axis", i);
                if let Some(s) = self.axis_plot_ui(ui, id, &title, len, h, curves, &markers, &marks) {
                    clicked = Some(s);
                }
            }
            if let Some(p) = self.probe.clone() {
                let mut curves = Vec::new();
                for (k, (id, g)) in p.curves.iter().enumerate() {
                    let Some(meta) = ws.project.episode_meta(id) else { continue };
                    let steps = token_steps(meta.len, m.stride());
                    curves.push(Curve {
                        name: format!("{} {}", if k == 0 { "A" } else { "B" }, p.model),
                        points: series(g, &steps, Mode { cumulative: self.cumulative, standard: None }),
                        color: if k == 0 { COLOR_A } else { COLOR_B },
                        style: if k == 0 { LineStyle::Solid } else { LineStyle::dashed_loose() },
                        peak: peak_step(g, &steps),
                    });
                }
                let title = format!("probe: '{}' (raw units: a typed phrasing has no dataset statistics)", p.text);
                let (markers, marks) = (self.markers(ws, &p.text), self.mark_spans(ws, &p.text));
                let id = ("fpl_inspect_probe", 0);
                if let Some(s) = self.axis_plot_ui(ui, id, &title, len, h, curves, &markers, &marks) {
                    clicked = Some(s);
                }
            }
        });
        if let Some(step) = clicked {
            self.timeline.playing = false;
            self.timeline.t_steps = step.clamp(0.0, len as f64).round();
        }
    }

    /// One plot; returns the step under the pointer while the plot is pressed or dragged.
    #[allow(clippy::too_many_arguments, reason = "one plot's parts, all different")]
    fn axis_plot_ui(
        &mut self,
        ui: &mut egui::Ui,
        id: impl std::hash::Hash + std::fmt::Debug,
        title: &str,
        len: usize,
        height: f32,
        curves: Vec<Curve>,
        markers: &[Marker],
        marks: &[MarkSpan],
    ) -> Option<f64> {
        ui.label(egui::RichText::new(title).strong());
        let cursor = self.timeline.step() as f64;
        let fg = ui.visuals().strong_text_color();
        // The y range from the curves alone, the labels placed inside it: placed from the last
        // frame's bounds, they widened the bounds a little every frame, so the picture depended
        // on how many frames had been drawn.
        let (bottom, top) = y_range(&curves);
        let out = crate::views::still_plot(id, height, len)
            .legend(Legend::default().position(egui_plot::Corner::LeftTop))
            .link_axis(egui::Id::unique("fpl_inspect_x"), [true, false])
            .y_axis_min_width(36.0)
            .include_y(bottom)
            .include_y(top)
            .show(ui, |p| {
                let dy = (top - bottom) * 0.1;
                for mk in marks {
                    let color = mk.color.gamma_multiply(0.3);
                    for s in if mk.last > mk.first { vec![mk.first, mk.last] } else { vec![mk.first] } {
                        p.vline(VLine::new("", s as f64).color(color).width(6.0));
                    }
                    let text = egui::RichText::new("mark").size(10.0).color(mk.color);
                    let at = PlotPoint::new(mk.first as f64, bottom + dy * 0.2);
                    p.text(Text::new("", at, text).anchor(egui::Align2::LEFT_BOTTOM));
                }
                for mk in markers {
                    let (width, alpha) = if mk.matched { (2.5, 1.0) } else { (1.0, 0.55) };
                    let color = mk.color.gamma_multiply(alpha);
                    p.vline(VLine::new("", mk.step as f64).color(color).width(width).style(LineStyle::dashed_dense()));
                    let text = egui::RichText::new(&mk.label).size(10.0).color(color);
                    p.text(
                        Text::new("", PlotPoint::new(mk.step as f64, top - dy * mk.row as f64), text)
                            .anchor(egui::Align2::LEFT_TOP),
                    );
                }
                for c in curves {
                    if let Some(s) = c.peak
                        && let Some(pt) = c.points.iter().find(|q| q[0] as usize == s)
                    {
                        let peak = Points::new("", vec![*pt]);
                        p.points(peak.shape(MarkerShape::Diamond).radius(4.0).color(c.color));
                    }
                    p.line(Line::new(c.name, c.points).color(c.color).style(c.style).width(1.6));
                }
                p.vline(VLine::new("", cursor).color(fg).width(1.5));
            });
        self.plots.push((out.response.rect, out.transform));
        let r = &out.response;
        if r.is_pointer_button_down_on() || r.dragged() {
            let pos = r.interact_pointer_pos()?;
            return Some(out.transform.value_from_position(pos).x);
        }
        None
    }
}

/// The y range a plot of `curves` shows: their values, and room above them for the event
/// labels (a range of -1 to 1 when there are none).
fn y_range(curves: &[Curve]) -> (f64, f64) {
    let ys = curves.iter().flat_map(|c| c.points.iter().map(|p| p[1])).filter(|y| y.is_finite());
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
    if lo > hi {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-3);
    (lo - 0.05 * span, hi + 0.35 * span)
}

#[cfg(test)]
mod tests {
    use super::{Mode, series};

    #[test]
    fn cumulative_ends_at_the_return_and_standardised_at_the_z_score() {
        let g = [0.5f32, -0.25, 1.0];
        let steps = [0, 4, 6];
        let raw = series(&g, &steps, Mode { cumulative: false, standard: None });
        assert_eq!(raw, vec![[0.0, 0.5], [4.0, -0.25], [6.0, 1.0]]);
        let sum = series(&g, &steps, Mode { cumulative: true, standard: None });
        assert!((sum[2][1] - 1.25).abs() < 1e-9);
        // (r - mu) / sigma with r = 1.25, mu = 0.25, sigma = 2: 0.5.
        let z = series(&g, &steps, Mode { cumulative: true, standard: Some((0.25, 2.0)) });
        assert!((z[2][1] - 0.5).abs() < 1e-9);
        let gz = series(&g, &steps, Mode { cumulative: false, standard: Some((0.25, 2.0)) });
        assert!((gz[0][1] - 0.25).abs() < 1e-9);
    }
}
