//! The workbench shell: top bar (project menu, view tabs), status bar (project, counts, jobs),
//! the central view, project opening off the UI thread, file dialogs, drag and drop, persistence.

use std::path::{Path, PathBuf};

use fpl_core::data::{PROJECT_FILE, PrefsFormat, Project, TaskKind};
use serde::{Deserialize, Serialize};

use crate::jobs::{JobOutput, Jobs, PickPurpose};
use crate::store_worker::StoreEvent;
use crate::train::TrainJobs;
use crate::views::{self, AnnotateView, DataView, InspectView, SteerAction, SteerView, TrainView, View};
use crate::workspace::{Workspace, load_project};

/// Demos generated for the default project on first run.
pub const DEFAULT_DEMOS: usize = 200;

/// What to open when the window starts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Startup {
    /// Nothing (tests).
    Nothing,
    /// This project folder.
    Open(PathBuf),
    /// The last project, or on first run the default Bimodal Square project (created if absent).
    LastOrDefault,
}

/// Where the default project lives: `$FPL_DEFAULT_PROJECT`, else `$XDG_DATA_HOME/fpl/bimodal-square`,
/// else `~/.local/share/fpl/bimodal-square`.
pub fn default_project_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("FPL_DEFAULT_PROJECT") {
        return PathBuf::from(p);
    }
    let data = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local").join("share")));
    data.unwrap_or_else(std::env::temp_dir).join("fpl").join("bimodal-square")
}

/// Application state; the settings are restored from eframe storage between runs.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct WorkbenchApp {
    /// The view shown in the central panel.
    pub view: View,
    /// The project opened last, reopened at start.
    pub last_project: Option<PathBuf>,
    /// Dark (true) or light theme.
    pub dark_mode: bool,
    pub annotate: AnnotateView,
    pub data: DataView,
    pub inspect: InspectView,
    pub train: TrainView,
    pub steer: SteerView,
    /// The open project.
    #[serde(skip)]
    pub workspace: Option<Workspace>,
    #[serde(skip)]
    pub jobs: Jobs,
    /// Reward and policy training (kept here so they outlive view switches).
    #[serde(skip)]
    pub train_jobs: TrainJobs,
    /// The last notice shown in the status bar.
    #[serde(skip)]
    pub notice: Option<String>,
    /// A problem shown above the view until dismissed (e.g. a folder that is not a project).
    #[serde(skip)]
    pub error: Option<String>,
}

impl Default for WorkbenchApp {
    fn default() -> Self {
        Self {
            view: View::Annotate,
            last_project: None,
            dark_mode: true,
            annotate: AnnotateView::default(),
            data: DataView::default(),
            inspect: InspectView::default(),
            train: TrainView::default(),
            steer: SteerView::default(),
            workspace: None,
            jobs: Jobs::default(),
            train_jobs: TrainJobs::default(),
            notice: None,
            error: None,
        }
    }
}

impl WorkbenchApp {
    /// Restores the state from eframe storage, installs the 3D renderer and opens `startup`.
    pub fn new(cc: &eframe::CreationContext<'_>, startup: Startup) -> Self {
        let mut app: Self = cc.storage.and_then(|s| eframe::get_value(s, eframe::APP_KEY)).unwrap_or_default();
        app.init(cc);
        match startup {
            Startup::Nothing => {}
            Startup::Open(dir) => app.open_project(&dir, &cc.egui_ctx),
            Startup::LastOrDefault => match app.last_project.clone().filter(|p| p.join(PROJECT_FILE).is_file()) {
                Some(dir) => app.open_project(&dir, &cc.egui_ctx),
                None => app.open_default_project(&default_project_dir(), &cc.egui_ctx),
            },
        }
        app
    }

    /// A fresh state that ignores storage, with a fixed pair-queue seed (tests and screenshots).
    pub fn fresh(cc: &eframe::CreationContext<'_>) -> Self {
        let mut app = Self::default();
        app.annotate.fix_seed(0);
        app.init(cc);
        app
    }

    /// A fresh state for a bare egui context without eframe (the frame-time benchmark).
    pub fn headless(ctx: &egui::Context) -> Self {
        let mut app = Self::default();
        app.annotate.fix_seed(0);
        app.apply_theme(ctx);
        app
    }

    fn init(&mut self, cc: &eframe::CreationContext<'_>) {
        if let Some(rs) = &cc.wgpu_render_state {
            crate::render::install(&cc.egui_ctx, rs);
        }
        self.apply_theme(&cc.egui_ctx);
    }

    fn apply_theme(&self, ctx: &egui::Context) {
        ctx.set_theme(if self.dark_mode { egui::Theme::Dark } else { egui::Theme::Light });
    }

    /// Opens the project in `dir` on a worker thread.
    pub fn open_project(&mut self, dir: &Path, ctx: &egui::Context) {
        let dir = dir.to_path_buf();
        let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
        self.error = None;
        self.jobs.spawn(format!("Opening {name}"), ctx, move |_| JobOutput::Opened(Box::new(load_project(&dir))));
    }

    /// Opens `dir` as the default Bimodal Square project, creating it and generating its demos
    /// (with progress) if they are absent.
    pub fn open_default_project(&mut self, dir: &Path, ctx: &egui::Context) {
        let dir = dir.to_path_buf();
        self.jobs.spawn(
            format!("Generating the demos of the default Bimodal Square project in {}", dir.display()),
            ctx,
            move |progress| {
                JobOutput::Opened(Box::new(prepare_default(&dir, progress).and_then(|()| load_project(&dir))))
            },
        );
    }

    /// Opens a project read on this thread (benchmarks and tests that need it at once).
    pub fn open_project_now(&mut self, dir: &Path, ctx: &egui::Context) {
        self.apply_opened(load_project(dir), ctx);
    }

    fn apply_opened(&mut self, result: Result<crate::workspace::LoadedProject, String>, ctx: &egui::Context) {
        match result {
            Ok(loaded) => {
                self.annotate.keep_draft(self.workspace.as_ref());
                let ws = Workspace::new(loaded, ctx);
                let mut notice = format!(
                    "Opened {}: {} episodes, {} labelled pairs ({:.2} s)",
                    ws.root().display(),
                    ws.project.episodes().len(),
                    ws.active_pairs.len(),
                    ws.open_secs
                );
                // A project the import window just made: what `fpl import` said about it.
                if let Some((_, summary)) = self.data.import.summary.take_if(|(dir, _)| dir == ws.root()) {
                    notice = summary;
                }
                if let Some(w) = ws.warnings.first() {
                    notice = format!("{notice}; warning: {w}");
                }
                self.last_project = Some(ws.root_buf());
                self.annotate.on_opened(&ws, ctx);
                self.data.reset();
                self.inspect.on_opened(&ws, ctx);
                self.train.refresh(&ws);
                self.steer.on_opened(&ws);
                self.workspace = Some(ws);
                self.notice = Some(notice);
                self.error = None;
            }
            Err(e) => self.error = Some(e),
        }
    }

    fn pick(&mut self, purpose: PickPurpose, ctx: &egui::Context) {
        let start = self.workspace.as_ref().map_or_else(default_project_dir, Workspace::root_buf);
        self.jobs.spawn("Waiting for the file dialog", ctx, move |_| {
            let dialog = rfd::FileDialog::new().set_directory(&start);
            let path = match purpose {
                PickPurpose::OpenProject => dialog.set_title("Open an FPL project folder").pick_folder(),
                PickPurpose::ImportJsonl => {
                    dialog.set_title("Import preferences (JSONL)").add_filter("JSONL", &["jsonl"]).pick_file()
                }
                PickPurpose::ImportFplFolder => {
                    dialog.set_title("Import preferences (FPL reference layout folder)").pick_folder()
                }
                PickPurpose::ExportFplFolder => {
                    dialog.set_title("Export preferences (FPL reference layout) into folder").pick_folder()
                }
                PickPurpose::ExportCsv => dialog
                    .set_title("Export preferences as CSV")
                    .set_file_name("preferences.csv")
                    .add_filter("CSV", &["csv"])
                    .save_file(),
            };
            JobOutput::Picked { purpose, path }
        });
    }

    /// Does what a file dialog was opened for with the chosen `path` (open, import, export) on a
    /// worker thread; `None` means the dialog was cancelled.
    pub fn on_picked(&mut self, purpose: PickPurpose, path: Option<PathBuf>, ctx: &egui::Context) {
        let Some(path) = path else {
            self.notice = Some("No file chosen (cancelled, or no file dialog is available here)".into());
            return;
        };
        if purpose == PickPurpose::OpenProject {
            self.open_project(&path, ctx);
            return;
        }
        let Some(root) = self.workspace.as_ref().map(Workspace::root_buf) else { return };
        match purpose {
            PickPurpose::ImportJsonl | PickPurpose::ImportFplFolder => {
                self.jobs.spawn("Importing preferences", ctx, move |_| {
                    JobOutput::Imported(
                        Project::open(&root)
                            .and_then(|p| fpl_core::data::import_prefs(&p, &path))
                            .map(|r| r.to_string())
                            .map_err(|e| e.to_string()),
                    )
                });
            }
            PickPurpose::ExportFplFolder | PickPurpose::ExportCsv => {
                let format = if purpose == PickPurpose::ExportCsv { PrefsFormat::Csv } else { PrefsFormat::Fpl };
                self.jobs.spawn("Exporting preferences", ctx, move |_| {
                    JobOutput::Message(
                        Project::open(&root)
                            .and_then(|p| fpl_core::data::export_prefs(&p, format, &path))
                            .map(|r| r.to_string())
                            .map_err(|e| e.to_string()),
                    )
                });
            }
            PickPurpose::OpenProject => {}
        }
    }

    /// Takes finished jobs and store replies.
    fn poll(&mut self, ctx: &egui::Context) {
        for out in self.jobs.poll() {
            match out {
                JobOutput::Opened(result) => self.apply_opened(*result, ctx),
                JobOutput::Picked { purpose, path } => self.on_picked(purpose, path, ctx),
                JobOutput::Imported(result) => match result {
                    Ok(msg) => {
                        self.notice = Some(msg.trim().replace('\n', "; "));
                        if let Some(ws) = &mut self.workspace
                            && let Err(e) = ws.store.reload()
                        {
                            self.error = Some(e);
                        }
                    }
                    Err(e) => self.error = Some(format!("import failed: {e}")),
                },
                JobOutput::Message(Ok(msg)) => self.notice = Some(msg.trim().replace('\n', "; ")),
                JobOutput::Message(Err(e)) => self.error = Some(e),
            }
        }
        self.poll_training(ctx);
        let Some(ws) = &mut self.workspace else { return };
        self.inspect.poll(ws, ctx);
        for reply in ws.store.poll() {
            ws.set_active_pairs(reply.active.clone());
            if let StoreEvent::Reloaded(Err(e)) = &reply.event {
                self.error = Some(format!("cannot re-read the preferences: {e}"));
            }
            self.annotate.on_store_reply(&reply, ws, ctx);
        }
    }

    /// Takes ended training jobs: a new reward model refreshes the scores and the curves.
    fn poll_training(&mut self, ctx: &egui::Context) {
        for done in self.train_jobs.poll() {
            let Some(ws) = &mut self.workspace else { continue };
            match &done.result {
                Ok(d) => {
                    if let Some(name) = &d.reward_model {
                        ws.scores = d.scores.clone().map(std::sync::Arc::new);
                        self.inspect.reload_model(ws, ctx);
                        self.notice = Some(format!("Reward model {name} trained; scores and curves refreshed"));
                    } else {
                        self.notice = Some(format!("{} finished", done.label));
                    }
                }
                Err(e) => self.notice = Some(format!("{} failed: {e}", done.label)),
            }
            self.train.refresh(ws);
            self.steer.on_opened(ws);
        }
    }

    /// True while a job runs, the store writes, or a view reads episodes (tests wait on this).
    pub fn busy(&self) -> bool {
        self.jobs.busy()
            || !self.train_jobs.running.is_empty()
            || self.inspect.is_loading()
            || self.annotate.is_loading()
            || self.data.is_loading()
            || self.data.import.is_busy()
            || self.steer.is_loading()
            || self.workspace.as_ref().is_some_and(|w| w.store.pending() > 0)
    }

    fn dropped_ui(&mut self, ui: &egui::Ui) {
        let ctx = ui.ctx().clone();
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect()
        });
        if let Some(path) = dropped.into_iter().next() {
            let dir = if path.is_file() { path.parent().map(Path::to_path_buf).unwrap_or(path) } else { path };
            self.open_project(&dir, &ctx);
        }
        if ctx.input(|i| !i.raw.hovered_files.is_empty()) {
            let screen = ctx.content_rect();
            let painter = ctx.layer_painter(egui::LayerId::new(egui::Order::Foreground, egui::Id::unique("fpl_drop")));
            painter.rect_filled(screen, 0.0, egui::Color32::from_black_alpha(160));
            painter.text(
                screen.center(),
                egui::Align2::CENTER_CENTER,
                "Drop a project folder to open it",
                egui::FontId::proportional(22.0),
                egui::Color32::WHITE,
            );
        }
    }

    fn top_bar_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("Project", |ui| {
                if ui.button("Open folder...").clicked() {
                    self.pick(PickPurpose::OpenProject, &ctx);
                    ui.close();
                }
                if ui.button("Open the default project").clicked() {
                    self.open_default_project(&default_project_dir(), &ctx);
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
            match &self.workspace {
                Some(ws) => {
                    ui.label(format!("Project: {}", ws.root().display()));
                    ui.separator();
                    ui.label(format!(
                        "{} episodes, {} pairs / {} labels stored",
                        ws.project.episodes().len(),
                        ws.active_pairs.len(),
                        ws.label_count()
                    ));
                    ui.separator();
                    ui.label(format!(
                        "session: {} pairs, {} labels",
                        self.annotate.session.pairs_done, self.annotate.session.labels_done
                    ));
                }
                None => {
                    ui.weak("No project open");
                }
            }
            ui.separator();
            if self.jobs.is_empty() && self.train_jobs.running.is_empty() {
                ui.weak("No background jobs");
            } else if !self.jobs.is_empty() {
                self.jobs.status_ui(ui);
            }
            self.train_jobs.status_ui(ui);
            if let Some(notice) = &self.notice {
                ui.separator();
                ui.label(notice);
            }
        });
    }

    fn central_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if let Some(e) = self.error.clone() {
            egui::Frame::new().fill(ui.visuals().error_fg_color.gamma_multiply(0.15)).inner_margin(6.0).show(
                ui,
                |ui| {
                    ui.horizontal_wrapped(|ui| {
                        ui.colored_label(ui.visuals().error_fg_color, e);
                        if ui.small_button("Dismiss").clicked() {
                            self.error = None;
                        }
                    });
                },
            );
        }
        match self.view {
            View::Annotate => match &mut self.workspace {
                Some(ws) => self.annotate.ui(ui, ws),
                None if self.jobs.busy() => self.jobs.overview_ui(ui),
                None => views::empty_state_ui(
                    ui,
                    "Annotate",
                    "Open a project (Project > Open folder..., or drop a folder on the window) to annotate pairs.",
                ),
            },
            View::Data => {
                // Labels another process (fpl serve) writes show up in the Annotators panel.
                if let Some(ws) = &mut self.workspace
                    && self.data.store_grew(ws)
                    && let Err(e) = ws.store.reload()
                {
                    self.error = Some(e);
                }
                ui.ctx().request_repaint_after(std::time::Duration::from_secs(2));
                match self.data.ui(ui, self.workspace.as_ref()) {
                    Some(crate::data::DataAction::Pick(purpose)) => self.pick(purpose, &ctx),
                    Some(crate::data::DataAction::Open(dir)) => self.open_project(&dir, &ctx),
                    None => {}
                }
            }
            View::Inspect => match &self.workspace {
                Some(ws) => {
                    let pair = self.annotate.session.pair.as_ref().map(|p| (p.a.clone(), p.b.clone()));
                    self.inspect.ui(ui, ws, pair);
                }
                None => views::empty_state_ui(ui, "Inspect", "Open a project to see its reward curves."),
            },
            View::Train => match &self.workspace {
                Some(ws) => self.train.ui(ui, ws, &mut self.train_jobs),
                None => views::empty_state_ui(ui, "Train", "Open a project to train its reward model and policy."),
            },
            View::Steer => match &self.workspace {
                Some(ws) => match self.steer.ui(ui, ws) {
                    Some(SteerAction::GoToTrain) => self.view = View::Train,
                    Some(SteerAction::Reopen) => {
                        let root = ws.root_buf();
                        self.open_project(&root, &ctx);
                    }
                    None => {}
                },
                None => views::empty_state_ui(ui, "Steer", "Open a project, train a policy, then steer it here."),
            },
        }
    }

    /// One frame of the whole workbench (eframe's `ui` calls this; the benchmark calls it directly).
    pub fn shell_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        if self.view == View::Annotate
            && let Some(ws) = &mut self.workspace
        {
            self.annotate.keys(&ctx, ws);
        }
        self.dropped_ui(ui);
        egui::Panel::top("top_bar").show(ui, |ui| self.top_bar_ui(ui));
        egui::Panel::bottom("status_bar").show(ui, |ui| self.status_bar_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| self.central_ui(ui));
    }

    /// Keeps an unsubmitted pair as a draft and waits for queued store writes (window closing).
    pub fn prepare_to_close(&mut self) {
        self.annotate.keep_draft(self.workspace.as_ref());
        if let Some(ws) = &mut self.workspace {
            ws.store.flush();
        }
    }
}

/// Creates the default project in `dir` if needed and generates its demos if it has none.
fn prepare_default(dir: &Path, progress: &crate::jobs::Progress) -> Result<(), String> {
    use std::sync::atomic::Ordering;
    let kind = TaskKind::BimodalSquare;
    let mut project =
        Project::open_or_create(dir, kind).map_err(|e| format!("cannot create the default project: {e}"))?;
    if project.episodes().is_empty() {
        progress.total.store(DEFAULT_DEMOS, Ordering::Relaxed);
        let episodes = fpl_core::sim::generate_demos(kind, DEFAULT_DEMOS, 0, &|done| {
            progress.done.store(done, Ordering::Relaxed);
        })
        .map_err(|e| format!("cannot generate the default demos: {e}"))?;
        project.add_episodes(&episodes).map_err(|e| format!("cannot store the default demos: {e}"))?;
    }
    if !dir.join("scene.json").is_file() {
        let task = fpl_core::sim::make_task(kind).map_err(|e| format!("cannot build the scene: {e}"))?;
        project.save_scene(&task.scene()).map_err(|e| e.to_string())?;
    }
    Ok(())
}

impl eframe::App for WorkbenchApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.shell_ui(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.annotate.keep_draft(self.workspace.as_ref());
        eframe::set_value(storage, eframe::APP_KEY, self);
    }

    fn on_exit(&mut self) {
        self.prepare_to_close();
    }
}
