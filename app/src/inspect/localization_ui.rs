//! The localization figure: per axis, the steps from its event to its largest |g_t| in episodes A
//! and B, and the mean distance over the project, with the chance levels of its shares; the same
//! over the held-out episodes (those no active pair names), with their own chance levels.

use egui_plot::{Bar, BarChart, Legend, Plot};

use super::InspectView;
use super::curves_ui::{COLOR_A, COLOR_B};
use crate::workspace::Workspace;
use fpl_core::data::EpisodeMeta;
use fpl_core::eval::chance::{ChanceLevels, Scored, chance_levels, scored, split_by_pairs};
use fpl_core::eval::localization::{WINDOW, episode_measures};

/// The chance levels of the current model over the project's episodes, and what they depend on
/// (the model, the number of active pairs and of episodes), so they are computed once, not every frame.
pub(super) struct ChanceCache {
    key: (String, usize, usize),
    levels: ChanceLevels,
    /// The model and its chance levels on the held-out episodes.
    held_out: Scored,
}

/// The chance levels of `m` over the episodes it has curves of, the timing-only medians over the
/// episodes in the workspace's training pairs (active and not stale); and the model's measures
/// and chance levels over the held-out episodes.
fn chance_of(m: &crate::inspect::ModelCurves, ws: &Workspace) -> (ChanceLevels, Scored) {
    let pairs = ws.active_pairs.iter().filter(|p| !ws.project.is_stale(p));
    let (training, held_out) = split_by_pairs(ws.project.episodes(), pairs);
    let with_curves: Vec<&EpisodeMeta> =
        ws.project.episodes().iter().filter(|e| m.curves.contains_key(&e.id)).collect();
    let all = chance_levels(&with_curves, &training, m.axes(), m.stride(), WINDOW);
    (all, scored(&held_out, &training, m.axes(), &m.curves, m.stride(), WINDOW))
}

/// Offset of episode `id` on axis `i` of the current model.
fn offset(view: &InspectView, ws: &Workspace, id: Option<&String>, i: usize) -> Option<i64> {
    let m = view.model.as_ref()?;
    let id = id?;
    let meta = ws.project.episode_meta(id)?;
    let g = m.curves.get(id)?.get(i)?;
    episode_measures(&m.axes()[i], meta, g, m.stride()).map(|e| e.offset)
}

/// A share as a percentage ("-" for none).
fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{:.0}%", 100.0 * v))
}

/// The chance row of axis `i` under its model row: the timing-only predictor's mean distance,
/// then uniform g · timing-only for both shares; `median`: show the median event step it uses.
fn chance_row(ui: &mut egui::Ui, chance: &ChanceLevels, i: usize, median: bool) {
    let (u, t) = (&chance.uniform[i], &chance.timing[i]);
    let both = |u: Option<f64>, t: Option<f64>| format!("{} · {}", pct(u), pct(t));
    ui.weak("  chance");
    if median {
        ui.weak(chance.medians[i].map_or_else(|| "-".to_owned(), |s| format!("step {s}")));
    } else {
        ui.label("");
    }
    ui.label("");
    ui.label("");
    ui.weak(if t.n > 0 { format!("- · {:.1}", t.mean_abs) } else { "-".into() });
    ui.weak(both(u.event_share, t.mean_event_share()));
    ui.weak(both(u.handling_share, t.mean_handling_share()));
    ui.end_row();
}

impl InspectView {
    pub(super) fn localization_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        ui.heading("Localization");
        let Some(m) = self.model.clone() else {
            ui.weak("no model");
            return;
        };
        let key = (m.name().to_owned(), ws.active_pairs.len(), ws.project.episodes().len());
        if self.chance.as_ref().is_none_or(|c| c.key != key) {
            let (levels, held_out) = chance_of(&m, ws);
            self.chance = Some(ChanceCache { key, levels, held_out });
        }
        let Some((chance, held)) = self.chance.as_ref().map(|c| (&c.levels, &c.held_out)) else { return };
        ui.weak(
            "steps from the axis's event to its largest |g| (+ = after); over the project: the mean \
             offset, the share of |g| within 10 steps of the event, and the share of the two objects' \
             handling-window |g| on the right object, and the ripple every episode shares (the share of \
             the curves' power in their mean at periods under 64 steps, first 256 steps); below each axis its chance levels: uniform g · \
             peak at the median event step of the labelled episodes; then the same over the held-out \
             episodes (in no pair), which training never saw",
        );
        let cell = |d: Option<i64>| d.map_or_else(|| "-".to_owned(), |d| format!("{d:+}"));
        let mut bars = [Vec::new(), Vec::new(), Vec::new()];
        egui::Grid::new("fpl_localization").striped(true).show(ui, |ui| {
            ui.strong("axis");
            ui.strong("event");
            ui.strong("A");
            ui.strong("B");
            ui.strong("project |d|");
            ui.strong("at event");
            ui.strong("right object");
            ui.strong("ripple");
            ui.end_row();
            for (i, axis) in m.axes().iter().enumerate() {
                let loc = &m.localization[i];
                let (a, b) =
                    (offset(self, ws, self.episode_a.as_ref(), i), offset(self, ws, self.episode_b.as_ref(), i));
                ui.label(axis);
                ui.label(loc.event.as_deref().unwrap_or("none"));
                ui.label(cell(a));
                ui.label(cell(b));
                ui.label(if loc.n > 0 { format!("{:.1} (n={})", loc.mean_abs, loc.n) } else { "-".into() });
                ui.label(pct(loc.mean_event_share()));
                ui.label(pct(loc.mean_handling_share()));
                ui.label(m.periodic[i].map_or_else(|| "-".to_owned(), |v| format!("{:.1}%", 100.0 * v)));
                ui.end_row();
                chance_row(ui, chance, i, true);
                let h = &held.model[i];
                ui.weak(format!("  held out ({} ep.)", held.episodes));
                ui.label("");
                ui.label("");
                ui.label("");
                ui.label(if h.n > 0 { format!("{:.1} (n={})", h.mean_abs, h.n) } else { "-".into() });
                ui.label(pct(h.mean_event_share()));
                ui.label(pct(h.mean_handling_share()));
                ui.end_row();
                chance_row(ui, &held.chance, i, false);
                let x = i as f64;
                if let Some(a) = a {
                    bars[0].push(Bar::new(x - 0.25, a as f64).width(0.22).name(format!("A {axis}")));
                }
                if let Some(b) = b {
                    bars[1].push(Bar::new(x, b as f64).width(0.22).name(format!("B {axis}")));
                }
                if loc.n > 0 {
                    bars[2].push(Bar::new(x + 0.25, loc.mean_abs).width(0.22).name(format!("project {axis}")));
                }
            }
        });
        let axes: Vec<String> = m.axes().to_vec();
        let [a, b, p] = bars;
        let project_color = ui.visuals().weak_text_color();
        Plot::new("fpl_localization_plot")
            .height(140.0)
            .legend(Legend::default())
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .x_axis_formatter(move |mark, _| {
                let i = mark.value.round();
                if (mark.value - i).abs() < 1e-6 && i >= 0.0 {
                    axes.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_axis_label("steps")
            .show(ui, |p_ui| {
                p_ui.bar_chart(BarChart::new("A", a).color(COLOR_A));
                p_ui.bar_chart(BarChart::new("B", b).color(COLOR_B));
                p_ui.bar_chart(BarChart::new("project mean |d|", p).color(project_color));
            });
    }
}
