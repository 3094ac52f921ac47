//! The Data view's "Import dataset..." window: a robomimic HDF5 file or a LeRobot dataset folder
//! (typed, or chosen in a native dialog), its format detected as the path is typed, the new
//! project's folder, and Import. The import is `fpl import` in a child process
//! ([`crate::import_child::in_child`]): the same checks and messages as the command line, a
//! progress bar from the episodes read, Cancel, and the window survives a crash of a file
//! library. A refused or cancelled dataset shows the command's error and writes nothing; an
//! imported one is opened.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use fpl_core::dataset::{Format, ImportOptions};
use poll_promise::Promise;

use crate::jobs::Progress;

/// What the import finished with: the project and the summary, or the error to show.
type Outcome = Result<(PathBuf, String), String>;

/// The import window's state.
#[derive(Default)]
pub struct ImportDialog {
    pub open: bool,
    /// The dataset: an HDF5 file or a LeRobot root folder.
    pub source: String,
    /// The new project's folder (must not exist, or be empty).
    pub project: String,
    /// The program whose `import` command reads the dataset (default: this one). Tests point it
    /// at the `fpl` binary, since theirs is the test harness.
    pub exe: Option<PathBuf>,
    /// The source the format was last detected for, and what was found.
    detected: Option<(String, Result<Format, String>)>,
    pub error: Option<String>,
    /// The last import's project and its summary, as `fpl import` prints it (what was read,
    /// what was not imported), until the app shows it when that project opens.
    pub summary: Option<(PathBuf, String)>,
    running: Option<(Arc<Progress>, Promise<Outcome>)>,
    /// Set by Cancel: the running import's child is stopped.
    cancel: Arc<AtomicBool>,
    picking: Option<Promise<Option<PathBuf>>>,
}

impl ImportDialog {
    /// Whether an import is running.
    pub fn is_busy(&self) -> bool {
        self.running.is_some()
    }

    /// The detected format of the typed source (detected again only when it changes).
    fn format(&mut self) -> Result<Format, String> {
        let source = self.source.trim().to_owned();
        if let Some((s, found)) = &self.detected
            && *s == source
        {
            return found.clone();
        }
        let found = if source.is_empty() {
            Err("choose a file or folder".to_owned())
        } else {
            fpl_core::dataset::detect(Path::new(&source)).map_err(|e| e.to_string())
        };
        self.detected = Some((source, found.clone()));
        found
    }

    /// Draws the window when open; returns the folder of a project just imported (to open).
    pub fn ui(&mut self, ctx: &egui::Context) -> Option<PathBuf> {
        self.take_pick();
        let imported = self.take_outcome();
        if !self.open {
            return imported;
        }
        let mut open = true;
        egui::Window::new("Import dataset")
            .open(&mut open)
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_TOP, [0.0, 90.0])
            .default_width(560.0)
            .show(ctx, |ui| self.form_ui(ui));
        // The close button does not stop a running import: it finishes (or fails) and reports.
        self.open = open || self.running.is_some();
        imported
    }

    fn form_ui(&mut self, ui: &mut egui::Ui) {
        let running = self.running.is_some();
        ui.label("A robomimic HDF5 file, or a LeRobot dataset's root folder (the one holding meta/info.json).");
        ui.add_space(4.0);
        egui::Grid::new("fpl_import_form").num_columns(2).spacing([8.0, 6.0]).show(ui, |ui| {
            let label = ui.label("Dataset");
            ui.horizontal(|ui| {
                ui.add_enabled(!running, egui::TextEdit::singleline(&mut self.source).desired_width(300.0))
                    .labelled_by(label.id);
                if ui.add_enabled(!running && self.picking.is_none(), egui::Button::new("File...")).clicked() {
                    self.pick(false, ui.ctx());
                }
                if ui.add_enabled(!running && self.picking.is_none(), egui::Button::new("Folder...")).clicked() {
                    self.pick(true, ui.ctx());
                }
            });
            ui.end_row();
            ui.label("Format");
            match self.format() {
                Ok(f) => ui.label(match f {
                    Format::Robomimic => "robomimic (HDF5)",
                    Format::Lerobot => "LeRobot",
                }),
                Err(e) => ui.colored_label(ui.visuals().warn_fg_color, e),
            };
            ui.end_row();
            let label = ui.label("New project");
            // A typed dataset path suggests the folder a chosen one would fill in.
            let typed = self.source.trim();
            let hint = if typed.is_empty() { String::new() } else { beside(Path::new(typed)).display().to_string() };
            let field = egui::TextEdit::singleline(&mut self.project).hint_text(hint).desired_width(300.0);
            ui.add_enabled(!running, field).labelled_by(label.id);
            ui.end_row();
        });
        ui.add_space(6.0);
        if let Some((progress, _)) = &self.running {
            let (done, total) = progress.get();
            let frac = if total == 0 { 0.0 } else { done as f32 / total as f32 };
            let text = if total == 0 { "reading the dataset".to_owned() } else { format!("{done} / {total} episodes") };
            ui.add(egui::ProgressBar::new(frac).text(text).animate(total == 0));
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e.as_str());
        }
        let ready = self.format().is_ok() && !running;
        ui.horizontal(|ui| {
            if ui.add_enabled(ready, egui::Button::new("Import")).clicked() {
                self.start(ui.ctx());
            }
            if running && ui.button("Cancel").clicked() {
                self.cancel.store(true, Ordering::Relaxed);
            }
        });
    }

    /// Opens the native file (or folder) dialog on its own thread.
    fn pick(&mut self, folder: bool, ctx: &egui::Context) {
        let start = PathBuf::from(self.source.trim());
        let start = if start.is_dir() { start } else { start.parent().map(Path::to_path_buf).unwrap_or_default() };
        let ctx = ctx.clone();
        self.picking = Some(Promise::spawn_thread("fpl-import-dialog", move || {
            let mut dialog = rfd::FileDialog::new().set_title("Import a dataset");
            if start.is_dir() {
                dialog = dialog.set_directory(&start);
            }
            let path =
                if folder { dialog.pick_folder() } else { dialog.add_filter("HDF5", &["hdf5", "h5"]).pick_file() };
            ctx.request_repaint();
            path
        }));
    }

    fn take_pick(&mut self) {
        let Some(p) = self.picking.take() else { return };
        match p.try_take() {
            Ok(Some(path)) => self.set_source(&path),
            Ok(None) => {}
            Err(p) => self.picking = Some(p),
        }
    }

    /// Sets the dataset, and the new project's folder when none is typed: beside the dataset,
    /// named after it.
    pub fn set_source(&mut self, path: &Path) {
        self.source = path.display().to_string();
        if self.project.trim().is_empty() {
            self.project = beside(path).display().to_string();
        }
        self.error = None;
    }

    /// Starts the import in a child process.
    fn start(&mut self, ctx: &egui::Context) {
        let Ok(format) = self.format() else { return };
        let exe = match self.exe.clone().map_or_else(std::env::current_exe, Ok) {
            Ok(exe) => exe,
            Err(e) => {
                self.error = Some(format!("cannot find this program to run the import: {e}"));
                return;
            }
        };
        let source = PathBuf::from(self.source.trim());
        if self.project.trim().is_empty() {
            self.project = beside(&source).display().to_string();
        }
        let project = PathBuf::from(self.project.trim());
        let progress = Arc::new(Progress::default());
        let (p, ctx) = (Arc::clone(&progress), ctx.clone());
        self.cancel = Arc::new(AtomicBool::new(false));
        let cancel = Arc::clone(&self.cancel);
        self.error = None;
        self.running = Some((
            progress,
            Promise::spawn_thread("fpl-import", move || {
                let report = |done: usize, total: usize| {
                    p.total.store(total, Ordering::Relaxed);
                    p.done.store(done, Ordering::Relaxed);
                    ctx.request_repaint();
                };
                let out = crate::import_child::in_child(
                    &exe,
                    format,
                    &source,
                    &project,
                    &ImportOptions::default(),
                    &cancel,
                    report,
                )
                .map(|summary| (project, summary.trim().to_owned()))
                .map_err(|e| format!("{e:#}"));
                ctx.request_repaint();
                out
            }),
        ));
    }

    /// A finished import: the project to open (the window closes), or its error (shown in it).
    fn take_outcome(&mut self) -> Option<PathBuf> {
        let (progress, promise) = self.running.take()?;
        match promise.try_take() {
            Ok(Ok((project, summary))) => {
                self.summary = Some((project.clone(), summary));
                self.open = false;
                self.source.clear();
                self.project.clear();
                Some(project)
            }
            Ok(Err(e)) => {
                self.error = Some(e);
                None
            }
            Err(promise) => {
                self.running = Some((progress, promise));
                None
            }
        }
    }
}

/// The new project's folder for a dataset: beside it, named after it.
fn beside(dataset: &Path) -> PathBuf {
    let stem = dataset.file_stem().map_or_else(|| "dataset".into(), |s| s.to_string_lossy().into_owned());
    dataset.with_file_name(format!("{stem}-project"))
}
