//! The workbench shell: top bar with the project menu and view tabs, status bar, central view.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::views::{self, View};

/// Application state restored from eframe storage between runs.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct WorkbenchApp {
    /// The view shown in the central panel.
    pub view: View,
    /// The project opened last, reopened at start.
    pub last_project: Option<PathBuf>,
    /// Dark (true) or light theme.
    pub dark_mode: bool,
    /// The last error or notice shown in the status bar.
    #[serde(skip)]
    pub notice: Option<String>,
}

impl Default for WorkbenchApp {
    fn default() -> Self {
        Self { view: View::Annotate, last_project: None, dark_mode: true, notice: None }
    }
}

impl WorkbenchApp {
    /// Restores the state from eframe storage (or starts fresh) and applies the theme.
    pub fn new(cc: &eframe::CreationContext<'_>) -> Self {
        let app: Self = cc.storage.and_then(|s| eframe::get_value(s, eframe::APP_KEY)).unwrap_or_default();
        app.apply_theme(&cc.egui_ctx);
        app
    }

    /// A fresh state that ignores storage (tests and screenshots).
    pub fn fresh(cc: &eframe::CreationContext<'_>) -> Self {
        let app = Self::default();
        app.apply_theme(&cc.egui_ctx);
        app
    }

    fn apply_theme(&self, ctx: &egui::Context) {
        ctx.set_theme(if self.dark_mode { egui::Theme::Dark } else { egui::Theme::Light });
    }

    fn top_bar_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("Project", |ui| {
                if ui.button("Open folder...").clicked() {
                    self.notice = Some("Opening projects arrives with the Data view".to_owned());
                    ui.close();
                }
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("View", |ui| {
                if ui.checkbox(&mut self.dark_mode, "Dark theme").changed() {
                    self.apply_theme(ui.ctx());
                }
            });
            ui.separator();
            for view in View::ALL {
                ui.selectable_value(&mut self.view, view, view.label());
            }
        });
    }

    fn status_bar_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            match &self.last_project {
                Some(p) => ui.label(format!("Project: {}", p.display())),
                None => ui.weak("No project open"),
            };
            ui.separator();
            ui.weak("No background jobs");
            if let Some(notice) = &self.notice {
                ui.separator();
                ui.label(notice);
            }
        });
    }
}

impl eframe::App for WorkbenchApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::Panel::top("top_bar").show(ui, |ui| self.top_bar_ui(ui));
        egui::Panel::bottom("status_bar").show(ui, |ui| self.status_bar_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| views::view_ui(self.view, ui));
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, self);
    }
}
