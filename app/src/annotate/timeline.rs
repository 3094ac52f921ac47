//! The shared timeline of the two episodes: play/pause, scrub, speed, frame step, loop.
//! Time runs in control steps (20 Hz for the simulated tasks, the recording's rate for an imported
//! dataset: [`Timeline::rate`]); each episode shows `min(step, its length)`, so the
//! shorter one holds its last frame.

use serde::{Deserialize, Serialize};

/// Control steps per second of the simulated tasks' episodes.
pub const STEPS_PER_SEC: f64 = 20.0;
/// The playback speeds offered.
pub const SPEEDS: [f32; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// Playback state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Timeline {
    /// Current time in steps (fractional while playing).
    #[serde(skip)]
    pub t_steps: f64,
    #[serde(skip)]
    pub playing: bool,
    pub speed: f32,
    pub looping: bool,
    /// Steps per second of the episodes shown (the views set it from the project).
    #[serde(skip)]
    pub rate: f64,
}

impl Default for Timeline {
    fn default() -> Self {
        Self { t_steps: 0.0, playing: false, speed: 1.0, looping: true, rate: STEPS_PER_SEC }
    }
}

impl Timeline {
    /// The frame to show (a whole step).
    pub fn step(&self) -> usize {
        self.t_steps.max(0.0).floor() as usize
    }

    /// Advances by `dt_secs` of wall time when playing; `len` is the longer episode's length.
    pub fn advance(&mut self, dt_secs: f64, len: usize) {
        if !self.playing {
            return;
        }
        let end = len as f64;
        self.t_steps += dt_secs * self.rate * f64::from(self.speed);
        if self.t_steps > end {
            if self.looping && end > 0.0 {
                self.t_steps %= end + 1.0;
            } else {
                self.t_steps = end;
                self.playing = false;
            }
        }
    }

    /// One frame of a view: advances by the frame's time at `rate` steps per second over `len`
    /// steps, asks for the next frame while playing, and returns the step to show.
    pub fn tick(&mut self, ctx: &egui::Context, rate: f64, len: usize) -> usize {
        let dt = f64::from(ctx.input(|i| i.stable_dt).min(0.1));
        self.rate = rate;
        self.advance(dt, len);
        if self.playing {
            ctx.request_repaint();
        }
        self.step()
    }

    /// Moves by `frames` whole steps (pauses playback).
    pub fn step_by(&mut self, frames: i64, len: usize) {
        self.playing = false;
        let s = (self.step() as i64 + frames).clamp(0, len as i64);
        self.t_steps = s as f64;
    }

    /// Starts or stops playback (from the start if at the end).
    pub fn toggle(&mut self, len: usize) {
        if !self.playing && self.step() >= len {
            self.t_steps = 0.0;
        }
        self.playing = !self.playing;
    }

    /// The transport bar: play/pause, frame steps, scrubber, speed and loop.
    pub fn ui(&mut self, ui: &mut egui::Ui, len: usize) {
        ui.horizontal(|ui| {
            if ui.button(if self.playing { "Pause" } else { "Play" }).on_hover_text("Space").clicked() {
                self.toggle(len);
            }
            if ui.button("|<").on_hover_text("First frame").clicked() {
                self.step_by(-(len as i64), len);
            }
            if ui.button("<").on_hover_text("Previous frame (,)").clicked() {
                self.step_by(-1, len);
            }
            if ui.button(">").on_hover_text("Next frame (.)").clicked() {
                self.step_by(1, len);
            }
            let mut s = self.step();
            let slider = egui::Slider::new(&mut s, 0..=len.max(1)).show_value(false);
            let width = (ui.available_width() - 330.0).max(80.0);
            ui.spacing_mut().slider_width = width;
            if ui.add(slider).on_hover_text("Scrub").changed() {
                self.t_steps = s as f64;
                self.playing = false;
            }
            ui.monospace(format!("{:>4}/{len} {:>5.1} s", self.step(), self.step() as f64 / self.rate));
            let label = ui.label("Speed");
            egui::ComboBox::from_id_salt("fpl_speed")
                .width(60.0)
                .selected_text(format!("{}x", self.speed))
                .show_ui(ui, |ui| {
                    for s in SPEEDS {
                        ui.selectable_value(&mut self.speed, s, format!("{s}x"));
                    }
                })
                .response
                .labelled_by(label.id);
            ui.checkbox(&mut self.looping, "Loop");
        });
    }
}

#[cfg(test)]
mod tests {
    use super::Timeline;

    #[test]
    fn plays_at_twenty_steps_per_second_times_speed_and_stops_at_the_end() {
        let mut t = Timeline { playing: true, speed: 2.0, looping: false, ..Timeline::default() };
        t.advance(0.5, 100);
        assert_eq!(t.step(), 20);
        t.advance(10.0, 100);
        assert_eq!(t.step(), 100);
        assert!(!t.playing);
    }

    #[test]
    fn loops_back_and_frame_steps_clamp() {
        let mut t = Timeline { playing: true, speed: 1.0, looping: true, ..Timeline::default() };
        t.advance(5.25, 100); // 105 steps: past the end (100) -> wraps to 105 mod 101 = 4
        assert_eq!(t.step(), 4);
        t.step_by(-10, 100);
        assert_eq!(t.step(), 0);
        assert!(!t.playing);
        t.step_by(500, 100);
        assert_eq!(t.step(), 100);
    }
}
