//! The workbench's views (each in its own folder: `annotate/`, `inspect/`, `steer/`, `train/`,
//! `data/`), the tabs the shell picks one with, and what the views share.

pub use crate::annotate::AnnotateView;
#[cfg(feature = "native")]
pub use crate::data::DataView;
pub use crate::inspect::InspectView;
#[cfg(feature = "native")]
pub use crate::steer::{SteerAction, SteerView};
#[cfg(feature = "native")]
pub use crate::train::TrainView;

use serde::{Deserialize, Serialize};

/// The views of the workbench, in tab order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum View {
    Annotate,
    Inspect,
    Steer,
    Train,
    Data,
}

impl View {
    /// Every view in tab order.
    pub const ALL: [Self; 5] = [Self::Annotate, Self::Inspect, Self::Steer, Self::Train, Self::Data];

    /// The tab label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Annotate => "Annotate",
            Self::Inspect => "Inspect",
            Self::Steer => "Steer",
            Self::Train => "Train",
            Self::Data => "Data",
        }
    }
}

/// The empty state every view shows before a project is open.
pub fn empty_state_ui(ui: &mut egui::Ui, title: &str, hint: &str) {
    ui.vertical_centered(|ui| {
        ui.add_space(ui.available_height() * 0.35);
        ui.heading(title);
        ui.weak(hint);
    });
}

/// The colour of policy axis `i` in every per-axis plot (Steer's timeline and curves, Train's
/// validation accuracy).
pub fn axis_color(i: usize) -> egui::Color32 {
    const COLORS: [egui::Color32; 6] = [
        egui::Color32::from_rgb(90, 170, 255),
        egui::Color32::from_rgb(255, 150, 60),
        egui::Color32::from_rgb(110, 210, 120),
        egui::Color32::from_rgb(230, 90, 110),
        egui::Color32::from_rgb(190, 130, 230),
        egui::Color32::from_rgb(220, 200, 80),
    ];
    COLORS[i % COLORS.len()]
}

/// A plot that stays as drawn (no drag, zoom, scroll or box zoom): the time plots of Inspect,
/// Steer and the episode previews, with steps `0..=len` on x. `id` is any egui id source.
pub fn still_plot<'a>(id: impl egui::AsIdSalt, height: f32, len: usize) -> egui_plot::Plot<'a> {
    egui_plot::Plot::new(id)
        .height(height)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .include_x(0.0)
        .include_x(len as f64)
}
