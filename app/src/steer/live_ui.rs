//! The Steer view's live panel: the episode in the embedded 3D view (our renderer fed with the
//! simulator's body poses), the target per axis over the episode, and the per-axis reward curves.

use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};

use super::SteerView;
use crate::render::{FrameInstances, frame_instances, scene_view_ui};
use crate::views::axis_color;

fn small_plot(id: &str, height: f32, horizon: usize) -> Plot<'_> {
    crate::views::still_plot(id, height, horizon)
        // The episode fills the plot from the left: the legend goes where it has not reached yet.
        .legend(Legend::default().position(egui_plot::Corner::RightTop))
        // Labels on closer grid lines than the default (these plots are short).
        .custom_y_axes(vec![egui_plot::AxisHints::new_y().label_spacing(14.0..=22.0)])
}

impl SteerView {
    pub(super) fn live_ui(&mut self, ui: &mut egui::Ui) {
        let Some(setup) = self.setup().cloned() else {
            crate::views::empty_state_ui(ui, "Steer", "Loading the policy...");
            return;
        };
        let live = &self.live;
        let frame = if live.poses.is_empty() {
            FrameInstances::default()
        } else {
            frame_instances(&setup.scene, |b| crate::steer::pose_of(&live.poses, b))
        };
        let w = ui.available_width();
        let h = (ui.available_height() * 0.55).max(120.0);
        scene_view_ui(ui, 20, frame, &mut self.camera, egui::vec2(w, h));
        let live = &self.live;
        let now = live.step as f64;
        let horizon = setup.horizon;
        let weak = ui.visuals().weak_text_color();
        ui.label("Target per axis (σ)");
        let axes = setup.axes().to_vec();
        small_plot("fpl_steer_targets", 110.0, horizon)
            .include_y(-3.0)
            .include_y(3.0)
            // Lines at every 0.5 and 1 σ, labels at -3, 0 and 3 (the default spacer labels only 0 here).
            .y_grid_spacer(egui_plot::uniform_grid_spacer(|_| [0.5, 1.0, 3.0]))
            .show(ui, |p| {
                for (i, axis) in axes.iter().enumerate() {
                    // A step line: each target holds until the next change, up to now.
                    let mut pts: Vec<[f64; 2]> = Vec::new();
                    for (k, (s, t)) in live.targets.iter().enumerate() {
                        let v = f64::from(t.get(i).copied().unwrap_or(0.0));
                        if k > 0
                            && let Some(&[_, prev]) = pts.last()
                        {
                            pts.push([*s as f64, prev]);
                        }
                        pts.push([*s as f64, v]);
                    }
                    if let Some(&[_, v]) = pts.last() {
                        pts.push([now, v]);
                    }
                    // Not drawn as a band: the vertical steps share their x and a band would fill them.
                    p.line(
                        Line::new(axis.as_str(), PlotPoints::from(pts))
                            .color(axis_color(i))
                            .width(1.6)
                            .allow_band(false),
                    );
                }
                p.vline(VLine::new("", now).color(weak).width(1.0));
            });
        match &setup.reward {
            Some(model) => {
                ui.label(format!("Reward g per axis ({})", model.name));
                let plot_h = ui.available_height().max(80.0);
                small_plot("fpl_steer_rewards", plot_h, horizon).show(ui, |p| {
                    for (i, axis) in model.stats.axes.iter().enumerate() {
                        let pts: Vec<[f64; 2]> = live
                            .rewards
                            .get(i)
                            .map(|c| c.iter().map(|(s, g)| [*s as f64, f64::from(*g)]).collect())
                            .unwrap_or_default();
                        p.line(Line::new(axis.as_str(), PlotPoints::from(pts)).color(axis_color(i)).width(1.6));
                    }
                    p.vline(VLine::new("", now).color(weak).width(1.0));
                });
            }
            None => {
                ui.weak("Reward curves hidden: the project has no reward model (train one in the Train view).");
            }
        }
    }
}
