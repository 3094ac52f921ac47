//! The Steer view's target: one slider per policy axis in sigma units (-3..3) with the dataset's
//! distribution of that axis drawn under it, the automatic target, reset, named presets, and the
//! sampler's guidance and temperature.

use super::SteerView;
use crate::steer::{Command, Presets};
use crate::workspace::Workspace;

/// Slider range, in sigma.
pub const RANGE_SIGMA: f32 = 3.0;
/// Slider step, in sigma.
pub const STEP_SIGMA: f32 = 0.1;

/// `v` clamped to the slider's range and rounded to its step. The slider rounds the value it is
/// given when it is drawn (and reports a change): targets set from code go through this first,
/// so drawing them sends no spurious change of target (the rounding error left is ignored).
pub fn snap(v: f32) -> f32 {
    ((v.clamp(-RANGE_SIGMA, RANGE_SIGMA) / STEP_SIGMA).round() * STEP_SIGMA).clamp(-RANGE_SIGMA, RANGE_SIGMA)
}
const BINS: usize = 30;

/// Counts of `values` in [`BINS`] equal bins over -3..3 (values outside go to the end bins).
pub fn histogram(values: &[f32]) -> [u32; BINS] {
    let mut out = [0; BINS];
    for v in values.iter().filter(|v| v.is_finite()) {
        let x = ((v + RANGE_SIGMA) / (2.0 * RANGE_SIGMA) * BINS as f32).floor();
        out[(x.max(0.0) as usize).min(BINS - 1)] += 1;
    }
    out
}

/// Draws the histogram as a strip of bars `width` wide under a slider.
fn distribution_ui(ui: &mut egui::Ui, values: &[f32], width: f32) {
    let (rect, resp) = ui.allocate_exact_size(egui::vec2(width, 18.0), egui::Sense::hover());
    let counts = histogram(values);
    let max = counts.iter().copied().max().unwrap_or(0).max(1) as f32;
    let p = ui.painter();
    p.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
    let bar_w = rect.width() / BINS as f32;
    let color = ui.visuals().selection.bg_fill;
    for (i, c) in counts.iter().enumerate() {
        let h = rect.height() * *c as f32 / max;
        let x = rect.left() + i as f32 * bar_w;
        p.rect_filled(
            egui::Rect::from_min_max(egui::pos2(x, rect.bottom() - h), egui::pos2(x + bar_w - 1.0, rect.bottom())),
            0.0,
            color,
        );
    }
    resp.on_hover_text(format!("{} episodes of the dataset; ±3 σ across", values.len()));
}

impl SteerView {
    pub(super) fn sliders_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let Some(setup) = self.setup().cloned() else { return };
        ui.heading("Target (σ)");
        let axes = setup.axes();
        if axes.is_empty() {
            ui.weak(format!(
                "Policy {} ({}) is unconditioned: it has no axes to steer. Train an fpl or oracle policy.",
                setup.policy_id, setup.policy.config.method
            ));
            return;
        }
        let mut changed = false;
        for (i, axis) in axes.iter().enumerate() {
            let Some(v) = self.sliders.get_mut(i) else { continue };
            let width = ui.available_width().min(260.0);
            ui.scope(|ui| {
                ui.spacing_mut().slider_width = width - 60.0;
                let label = ui.label(axis);
                let before = *v;
                let r = ui
                    .add(egui::Slider::new(v, -RANGE_SIGMA..=RANGE_SIGMA).step_by(f64::from(STEP_SIGMA)))
                    .labelled_by(label.id);
                // The slider's own rounding of a snapped value (float error) is not a new target.
                changed |= r.changed() && (*v - before).abs() > STEP_SIGMA / 100.0;
            });
            distribution_ui(ui, setup.distribution.get(i).map_or(&[], Vec::as_slice), width - 60.0);
        }
        ui.horizontal(|ui| {
            if ui
                .button("Auto")
                .on_hover_text(
                    "The task's evaluation target, the one the experiment asks for (core/src/methods/task_settings/)",
                )
                .clicked()
            {
                self.sliders = setup.auto.values.iter().copied().map(snap).collect();
                changed = true;
            }
            if ui.button("Zero").on_hover_text("Every axis at the dataset's mean").clicked() {
                self.sliders.iter_mut().for_each(|v| *v = 0.0);
                changed = true;
            }
        });
        if changed {
            self.send(Command::Target(self.sliders.clone()));
        }
        self.presets_ui(ui, ws, axes);
        self.sampling_ui(ui, &setup);
    }

    /// Guidance and temperature: from the next chunk, like a target; "Saved" goes back to the
    /// policy's own values.
    fn sampling_ui(&mut self, ui: &mut egui::Ui, setup: &crate::steer::SteerSetup) {
        use fpl_core::policy::{GUIDANCE, Sampling, TEMPERATURES};
        let saved = setup.policy.sampling();
        let Some(mut s) = self.sampling else { return };
        ui.label("Sampling");
        let width = ui.available_width().min(260.0);
        let mut changed = false;
        ui.scope(|ui| {
            ui.spacing_mut().slider_width = width - 60.0;
            let label = ui.label("guidance");
            let r = ui.add(egui::Slider::new(&mut s.guidance, *GUIDANCE.start()..=*GUIDANCE.end()).step_by(0.1));
            changed |=
                r.labelled_by(label.id).on_hover_text("1: none; above 1 pushes the chunk towards the target").changed();
            let label = ui.label("temperature");
            // No step: a step counted from the range's start (0.01) would move 1.0 to 1.01 when drawn.
            let slider = egui::Slider::new(&mut s.temperature, *TEMPERATURES.start()..=*TEMPERATURES.end());
            let r = ui.add(slider.fixed_decimals(2));
            changed |= r.labelled_by(label.id).on_hover_text("the scale of the sampler's starting noise").changed();
        });
        ui.horizontal(|ui| {
            let text = format!("Saved ({} / {})", saved.guidance, saved.temperature);
            if ui.add_enabled(s != saved, egui::Button::new(text)).on_hover_text("The policy's own values").clicked() {
                s = saved;
                changed = true;
            }
        });
        if changed {
            let s = Sampling { temperature: s.temperature.max(*TEMPERATURES.start()), guidance: s.guidance };
            self.sampling = Some(s);
            self.send(Command::Sampling(s));
        }
    }

    fn presets_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace, axes: &[String]) {
        ui.label("Presets");
        let mut load = None;
        match &self.presets {
            Some(Ok(p)) => {
                ui.horizontal_wrapped(|ui| {
                    for name in p.presets.keys() {
                        if ui.small_button(name).clicked() {
                            load = p.values(name, axes);
                        }
                    }
                });
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            None => {}
        }
        if let Some(values) = load {
            self.sliders = values.into_iter().map(snap).collect();
            self.send(Command::Target(self.sliders.clone()));
        }
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.preset_name).hint_text("preset name").desired_width(140.0));
            let ok = !self.preset_name.trim().is_empty() && matches!(self.presets, Some(Ok(_)));
            if ui.add_enabled(ok, egui::Button::new("Save preset")).clicked() {
                let mut p = match &self.presets {
                    Some(Ok(p)) => p.clone(),
                    _ => Presets::default(),
                };
                p.insert(self.preset_name.trim(), axes, &self.sliders);
                match p.save(ws.root()) {
                    Ok(()) => self.presets = Some(Ok(p)),
                    Err(e) => self.message = Some(e),
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::{RANGE_SIGMA, histogram, snap};

    #[test]
    fn snap_rounds_to_the_slider_step_inside_the_range() {
        assert!((snap(1.466_661_5) - 1.5).abs() < 1e-6);
        assert!((snap(-0.04) - 0.0).abs() < 1e-6);
        assert!((snap(7.0) - RANGE_SIGMA).abs() < 1e-6);
        assert!((snap(-9.0) + RANGE_SIGMA).abs() < 1e-6);
    }

    #[test]
    fn histogram_puts_outliers_in_the_end_bins_and_skips_nan() {
        let h = histogram(&[-10.0, -3.0, 0.0, 2.99, 10.0, f32::NAN]);
        assert_eq!(h.iter().sum::<u32>(), 5);
        assert_eq!((h[0], h[15], h[29]), (2, 1, 2));
    }
}
