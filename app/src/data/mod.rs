//! The Data view: the project's episodes with filters (source, success, mode, length), a 3D
//! preview of the one clicked, and the project / preference file actions (native dialogs); the
//! dataset import window in [`import_ui`].

pub mod import_ui;

use std::path::PathBuf;
use std::sync::Arc;

use fpl_core::data::{Episode, EpisodeMeta, Source};
use poll_promise::Promise;
use serde::{Deserialize, Serialize};

use crate::annotate::Timeline;
use crate::jobs::PickPurpose;
use crate::media::episode_view_ui;
use crate::render::OrbitCamera;
use crate::workspace::Workspace;

/// Width of the episode list's columns (header and rows are two grids that must line up).
const COL_W: f32 = 96.0;

/// Filters of the episode list.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Filters {
    pub source: Option<Source>,
    pub success: Option<bool>,
    /// Substring of the task mode ("left", "bread").
    pub mode: String,
    pub min_len: usize,
    /// 0 = no upper bound.
    pub max_len: usize,
}

impl Filters {
    /// True if `m` passes every filter.
    pub fn keep(&self, m: &EpisodeMeta) -> bool {
        self.source.is_none_or(|s| s == m.source)
            && self.success.is_none_or(|s| s == m.success)
            && (self.mode.trim().is_empty() || m.mode.contains(self.mode.trim()))
            && m.len >= self.min_len
            && (self.max_len == 0 || m.len <= self.max_len)
    }
}

/// What the Data view asks the app to do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DataAction {
    /// Open a file dialog for this.
    Pick(PickPurpose),
    /// Open this project.
    Open(PathBuf),
}

/// State of the Data view.
#[derive(Default, Serialize, Deserialize)]
#[serde(default)]
pub struct DataView {
    pub filters: Filters,
    pub camera: OrbitCamera,
    #[serde(skip)]
    pub selected: Option<String>,
    #[serde(skip)]
    preview: Option<Episode>,
    /// The preview's camera pick and frame (imported datasets).
    #[serde(skip)]
    media: crate::media::EpisodeView,
    #[serde(skip)]
    loading: Option<Promise<Result<Episode, String>>>,
    #[serde(skip)]
    timeline: Timeline,
    #[serde(skip)]
    pub error: Option<String>,
    /// The "Import dataset..." window.
    #[serde(skip)]
    pub import: import_ui::ImportDialog,
    /// The store file's size when last looked at (0: no file yet), and when.
    #[serde(skip)]
    store_len: u64,
    #[serde(skip)]
    store_checked: Option<std::time::Instant>,
}

impl DataView {
    /// Forgets the preview (another project was opened).
    pub fn reset(&mut self) {
        *self = Self {
            filters: std::mem::take(&mut self.filters),
            camera: self.camera,
            // An import keeps running (and opens its project) whatever was opened meanwhile.
            import: std::mem::take(&mut self.import),
            ..Self::default()
        };
    }

    /// Whether the project's store file changed size since the last look (checked every 2 s):
    /// another process (`fpl serve`, a second workbench) wrote to it, so the store is re-read.
    pub fn store_grew(&mut self, ws: &Workspace) -> bool {
        if self.store_checked.is_some_and(|t| t.elapsed().as_secs_f64() < 2.0) {
            return false;
        }
        let first = self.store_checked.replace(std::time::Instant::now()).is_none();
        let len = std::fs::metadata(ws.project.prefs_path()).map_or(0, |m| m.len());
        // The first look re-reads too: labels written since the project was opened count.
        let grew = first || len != self.store_len;
        self.store_len = len;
        grew
    }

    /// Selects an episode and starts reading it for the preview.
    pub fn select(&mut self, ws: &Workspace, id: &str, ctx: &egui::Context) {
        self.selected = Some(id.to_owned());
        self.preview = None;
        self.error = None;
        self.timeline = Timeline { speed: self.timeline.speed, looping: self.timeline.looping, ..Timeline::default() };
        let (project, id, ctx) = (Arc::clone(&ws.project), id.to_owned(), ctx.clone());
        self.loading = Some(Promise::spawn_thread("fpl-load-preview", move || {
            let out = project.load_episode(&id).map_err(|e| format!("episode {id}: {e}"));
            ctx.request_repaint();
            out
        }));
    }

    /// True while the preview episode is being read (one read but not yet taken by the view is not).
    pub fn is_loading(&self) -> bool {
        self.loading.as_ref().is_some_and(|p| p.ready().is_none())
    }

    /// Draws the view; returns what the user asked for: a file dialog, or a project to open (one
    /// the import window just made).
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: Option<&Workspace>) -> Option<DataAction> {
        let mut pick = self.import.ui(ui.ctx()).map(DataAction::Open);
        ui.horizontal_wrapped(|ui| {
            if ui.button("Open project...").clicked() {
                pick = Some(DataAction::Pick(PickPurpose::OpenProject));
            }
            if ui.button("Import dataset...").clicked() {
                self.import.open = true;
            }
            ui.add_enabled_ui(ws.is_some(), |ui| {
                ui.separator();
                ui.label("Preferences:");
                if ui.button("Import JSONL...").clicked() {
                    pick = Some(DataAction::Pick(PickPurpose::ImportJsonl));
                }
                if ui.button("Import FPL folder...").clicked() {
                    pick = Some(DataAction::Pick(PickPurpose::ImportFplFolder));
                }
                if ui.button("Export FPL folder...").clicked() {
                    pick = Some(DataAction::Pick(PickPurpose::ExportFplFolder));
                }
                if ui.button("Export CSV...").clicked() {
                    pick = Some(DataAction::Pick(PickPurpose::ExportCsv));
                }
            });
        });
        ui.separator();
        let Some(ws) = ws else {
            crate::views::empty_state_ui(
                ui,
                "Data",
                "Open a project folder to list its episodes (Open project..., Import dataset..., or drop a folder on the window).",
            );
            return pick;
        };
        if let Some(p) = self.loading.take() {
            match p.try_take() {
                Ok(Ok(ep)) => self.preview = Some(ep),
                Ok(Err(e)) => self.error = Some(e),
                Err(p) => self.loading = Some(p),
            }
        }
        egui::Panel::right("fpl_data_preview").default_size(480.0).min_size(420.0).resizable(true).show(ui, |ui| {
            self.preview_ui(ui, ws);
        });
        egui::Panel::bottom("fpl_data_annotators").resizable(true).default_size(200.0).min_size(60.0).show(ui, |ui| {
            egui::CollapsingHeader::new("Annotators").default_open(true).show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .max_height(220.0)
                    .show(ui, |ui| crate::annotate::annotators_ui::annotators_ui(ui, ws));
            });
        });
        egui::CentralPanel::default().show(ui, |ui| self.list_ui(ui, ws));
        pick
    }

    fn filters_ui(&mut self, ui: &mut egui::Ui) {
        let f = &mut self.filters;
        ui.horizontal_wrapped(|ui| {
            let label = ui.label("Source");
            egui::ComboBox::from_id_salt("fpl_filter_source")
                .selected_text(match f.source {
                    None => "any",
                    Some(Source::Demo) => "demo",
                    Some(Source::Rollout) => "rollout",
                    Some(Source::Imported) => "imported",
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut f.source, None, "any");
                    ui.selectable_value(&mut f.source, Some(Source::Demo), "demo");
                    ui.selectable_value(&mut f.source, Some(Source::Rollout), "rollout");
                    ui.selectable_value(&mut f.source, Some(Source::Imported), "imported");
                })
                .response
                .labelled_by(label.id);
            let label = ui.label("Success");
            egui::ComboBox::from_id_salt("fpl_filter_success")
                .selected_text(match f.success {
                    None => "any",
                    Some(true) => "yes",
                    Some(false) => "no",
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut f.success, None, "any");
                    ui.selectable_value(&mut f.success, Some(true), "yes");
                    ui.selectable_value(&mut f.success, Some(false), "no");
                })
                .response
                .labelled_by(label.id);
            ui.label("Mode");
            ui.add(egui::TextEdit::singleline(&mut f.mode).hint_text("mode contains").desired_width(90.0));
            ui.label("Length");
            ui.add(egui::DragValue::new(&mut f.min_len).range(0..=100_000).prefix(">= "));
            ui.add(
                egui::DragValue::new(&mut f.max_len)
                    .range(0..=100_000)
                    .prefix("<= ")
                    .custom_formatter(|v, _| if v == 0.0 { "any".to_owned() } else { format!("{v}") }),
            );
        });
    }

    fn list_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        self.filters_ui(ui);
        let kept: Vec<&EpisodeMeta> = ws.project.episodes().iter().filter(|m| self.filters.keep(m)).collect();
        ui.weak(format!("{} of {} episodes", kept.len(), ws.project.episodes().len()));
        let mut clicked = None;
        let row_h = ui.text_style_height(&egui::TextStyle::Body) + 4.0;
        egui::Grid::new("fpl_episode_header").num_columns(6).min_col_width(COL_W).max_col_width(COL_W).show(ui, |ui| {
            for h in ["episode", "source", "mode", "length", "success", "events"] {
                ui.strong(h);
            }
            ui.end_row();
        });
        egui::ScrollArea::vertical().auto_shrink([false, false]).show_rows(ui, row_h, kept.len(), |ui, range| {
            egui::Grid::new("fpl_episode_rows")
                .num_columns(6)
                .min_col_width(COL_W)
                .max_col_width(COL_W)
                .striped(true)
                .show(ui, |ui| {
                    for m in &kept[range] {
                        let selected = self.selected.as_deref() == Some(m.id.as_str());
                        if ui.selectable_label(selected, &m.id).clicked() {
                            clicked = Some(m.id.clone());
                        }
                        ui.label(format!("{:?}", m.source).to_lowercase());
                        ui.label(&m.mode);
                        ui.label(m.len.to_string());
                        ui.label(if m.success { "yes" } else { "no" });
                        ui.label(m.events.len().to_string());
                        ui.end_row();
                    }
                });
        });
        if let Some(id) = clicked {
            let ctx = ui.ctx().clone();
            self.select(ws, &id, &ctx);
        }
    }

    fn preview_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let Some(id) = self.selected.clone() else {
            ui.weak("Click an episode to preview it.");
            return;
        };
        ui.heading(&id);
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
            return;
        }
        let Some(ep) = &self.preview else {
            ui.spinner();
            return;
        };
        let w = ui.available_width();
        let t = self.timeline.tick(ui.ctx(), ws.rate_hz, ep.meta.len);
        let size = egui::vec2(w, (w * 0.7).min(360.0));
        episode_view_ui(ui, 3, ws, Some(ep), t, &mut self.camera, &mut self.media, size);
        self.timeline.ui(ui, ep.meta.len);
        let m = &ep.meta;
        egui::Grid::new("fpl_preview_meta").num_columns(2).show(ui, |ui| {
            let rows = [
                ("task", m.task.to_string()),
                ("source", format!("{:?}", m.source).to_lowercase()),
                ("seed", m.seed.to_string()),
                ("length", format!("{} steps ({:.1} s)", m.len, m.len as f64 / ws.rate_hz)),
                ("success", if m.success { "yes".into() } else { "no".into() }),
                ("mode", m.mode.clone()),
                ("first success", m.first_success_step.map_or("-".into(), |s| format!("step {s}"))),
                (
                    "task words",
                    m.origin.as_ref().and_then(fpl_core::data::Origin::task_words).unwrap_or_else(|| "-".into()),
                ),
            ];
            for (k, v) in rows {
                ui.weak(k);
                ui.label(v);
                ui.end_row();
            }
        });
        if !m.events.is_empty() {
            ui.label("Events");
            for e in &m.events {
                ui.weak(format!("step {:>4}: {e}", e.step));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Filters;

    #[test]
    fn an_empty_filter_keeps_everything_and_length_bounds_apply() {
        let text = r#"{"id":"e","task":"bimodal-square","source":"demo","seed":1,"len":300,"obs_dim":1,
            "action_dim":1,"n_bodies":1,"success":true,"outcome":{"task":"square","peg":"right"},"mode":"right"}"#;
        let m: fpl_core::data::EpisodeMeta = serde_json::from_str(text).unwrap();
        assert!(Filters::default().keep(&m));
        assert!(!Filters { max_len: 200, ..Filters::default() }.keep(&m));
        assert!(Filters { min_len: 300, max_len: 300, ..Filters::default() }.keep(&m));
        assert!(!Filters { success: Some(false), ..Filters::default() }.keep(&m));
        assert!(!Filters { mode: "left".into(), ..Filters::default() }.keep(&m));
    }
}
