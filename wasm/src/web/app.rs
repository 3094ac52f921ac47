//! The web shell: a top bar with the Annotate and Inspect tabs around the desktop's own views,
//! a bundle opened from the page, and browser storage for every pair and draft until download.

use fpl_app::annotate::Draft;
use fpl_app::views::{AnnotateView, InspectView, empty_state_ui};
use fpl_app::workspace::Workspace;

use super::{performance_now, storage, with_shared};

#[derive(Clone, Copy, PartialEq, Eq)]
enum Tab {
    Annotate,
    Inspect,
}

/// The browser workbench.
pub struct WebApp {
    tab: Tab,
    annotate: AnnotateView,
    inspect: InspectView,
    workspace: Option<Workspace>,
    bundle_id: Option<String>,
    name: String,
    restored: usize,
    note: Option<String>,
    /// The draft as last written to browser storage (JSON), to write only changes.
    saved_draft: Option<String>,
    renderer: bool,
}

impl WebApp {
    pub fn new(cc: &eframe::CreationContext<'_>) -> Self {
        let renderer = cc.wgpu_render_state.as_ref().is_some_and(|rs| {
            fpl_app::render::install(&cc.egui_ctx, rs);
            true
        });
        cc.egui_ctx.set_theme(egui::Theme::Dark);
        Self {
            tab: Tab::Annotate,
            annotate: AnnotateView::default(),
            inspect: InspectView::default(),
            workspace: None,
            bundle_id: None,
            name: String::new(),
            restored: 0,
            note: None,
            saved_draft: None,
            renderer,
        }
    }

    fn open(&mut self, bundle: fpl_app::bundle::Bundle, ctx: &egui::Context) {
        let id = bundle.manifest.bundle_id.clone();
        let name = bundle.manifest.name.clone();
        let (added, problems) = storage::get(&id, "prefs").map(|t| storage::from_jsonl(&t)).unwrap_or_default();
        let restored = fpl_core::data::active_pairs(&added).len();
        let draft: Option<Draft> = storage::get(&id, "draft").and_then(|t| serde_json::from_str(&t).ok());
        let hook_id = id.clone();
        let persist = Box::new(move |entries: &[fpl_core::data::StoreEntry]| {
            let text = storage::to_jsonl(entries);
            let kept = storage::set(&hook_id, "prefs", Some(&text));
            with_shared(|s| {
                s.jsonl = text;
                if !kept {
                    s.status.error = Some("the browser refused to store the annotations: download them now".into());
                }
            });
        });
        let (mut ws, model) = match bundle.into_workspace(added, persist) {
            Ok(x) => x,
            Err(e) => {
                with_shared(|s| s.status.error = Some(e));
                return;
            }
        };
        // From `fpl serve`, an imported episode's frames come one request at a time.
        let cameras = ws.project.episodes().iter().any(|m| m.origin.as_ref().is_some_and(|o| !o.cameras.is_empty()));
        if let Some(token) = with_shared(|s| s.token.clone()).filter(|_| cameras && ws.frames.is_none()) {
            ws.frames = Some(Box::new(super::frames::ServerFrames::new(token, ctx.clone(), ws.project.episodes())));
        }
        with_shared(|s| {
            s.jsonl = storage::to_jsonl(ws.store.added_entries());
            s.download_name = format!("{name}-prefs.jsonl");
            s.status.error = problems.first().map(|p| format!("browser storage: {p}"));
        });
        self.annotate.draft = draft;
        self.saved_draft = None;
        self.annotate.on_opened(&ws, ctx);
        self.inspect.on_opened(&ws, ctx);
        if let Some(m) = model {
            self.inspect.set_model(m);
        }
        self.note = Some(if restored > 0 {
            format!("Opened {name}; {restored} annotated pair(s) restored from browser storage")
        } else {
            format!("Opened {name}")
        });
        self.restored = restored;
        self.bundle_id = Some(id);
        self.name = name;
        self.workspace = Some(ws);
    }

    fn poll(&mut self, ctx: &egui::Context) {
        if let Some(bundle) = with_shared(|s| s.inbox.take()) {
            self.open(bundle, ctx);
        }
        // A bundle dropped on the canvas: the browser reads it asynchronously, then it comes
        // through the inbox like one the page opened.
        for file in ctx.input(|i| i.raw.dropped_files.clone()) {
            wasm_bindgen_futures::spawn_local(async move {
                match file.bytes_async().await {
                    Ok(bytes) => {
                        let _ = super::open_bundle(&bytes);
                    }
                    Err(e) => with_shared(|s| s.status.error = Some(format!("cannot read the dropped file: {e}"))),
                }
            });
        }
        // In server mode the pairs are the server's annotator's (it stores them under that name).
        if let Some(who) = with_shared(|s| s.server.clone()) {
            self.annotate.annotator = who;
        }
        if let Some(view) = with_shared(|s| s.show.take()) {
            self.tab = if view == "inspect" { Tab::Inspect } else { Tab::Annotate };
        }
        let Some(ws) = &mut self.workspace else { return };
        self.inspect.poll(ws, ctx);
        for reply in ws.store.poll() {
            ws.set_active_pairs(reply.active.clone());
            self.annotate.on_store_reply(&reply, ws, ctx);
        }
    }

    /// Keeps the unsubmitted pair (a verdict given) in browser storage; removes it once submitted.
    fn persist_draft(&mut self) {
        let (Some(ws), Some(id)) = (&self.workspace, &self.bundle_id) else { return };
        self.annotate.keep_draft(Some(ws));
        let json = self.annotate.draft.as_ref().and_then(|d| serde_json::to_string(d).ok());
        if json != self.saved_draft {
            storage::set(id, "draft", json.as_deref());
            self.saved_draft = json;
        }
    }

    fn top_bar_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.strong("FPL Workbench");
            ui.separator();
            ui.selectable_value(&mut self.tab, Tab::Annotate, "Annotate");
            ui.selectable_value(&mut self.tab, Tab::Inspect, "Inspect");
            ui.separator();
            match &self.workspace {
                Some(ws) => {
                    let here = ws.store.added_entries().len();
                    ui.label(format!("{}: {} episodes", self.name, ws.project.episodes().len()));
                    ui.separator();
                    if let Some(who) = with_shared(|s| s.server.clone()) {
                        ui.label(format!("labelling as {who}: each submitted pair is stored on the server"));
                    } else if here > 0 {
                        let n = self.pairs_here();
                        ui.label(format!(
                            "{n} pair{} annotated here, kept in this browser: use \"Download preferences\" above",
                            if n == 1 { "" } else { "s" }
                        ));
                    } else {
                        ui.weak("annotations are kept in this browser until you download them");
                    }
                }
                None => {
                    ui.weak("no bundle open");
                }
            }
            if let Some(n) = &self.note {
                ui.separator();
                ui.weak(n);
            }
        });
    }

    fn pairs_here(&self) -> usize {
        self.workspace.as_ref().map_or(0, |ws| fpl_core::data::active_pairs(ws.store.added_entries()).len())
    }

    fn central_ui(&mut self, ui: &mut egui::Ui) {
        if let Some(e) = with_shared(|s| s.status.error.clone()) {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let Some(ws) = &mut self.workspace else {
            empty_state_ui(
                ui,
                "Open a project bundle",
                "Use \"Open the example project\" above, or pick or drop a .fplweb file \
                 (written by `fpl export-web --project DIR`).",
            );
            return;
        };
        match self.tab {
            Tab::Annotate => self.annotate.ui(ui, ws),
            Tab::Inspect => {
                let pair = self.annotate.session.pair.as_ref().map(|p| (p.a.clone(), p.b.clone()));
                self.inspect.ui(ui, ws, pair);
            }
        }
    }

    fn publish_status(&self) {
        let session = &self.annotate.session;
        let pair = session.pair.as_ref().map(|p| (p.a.clone(), p.b.clone()));
        let rows = session
            .rows
            .iter()
            .map(|r| (r.text.clone(), r.verdict.map(|v| v.as_str().to_owned()), r.marks.len()))
            .collect();
        let pairs_here = self.pairs_here();
        let episodes = self.workspace.as_ref().map_or(0, |ws| ws.project.episodes().len());
        let curve_axes = self.inspect.model().map_or(0, |m| m.axes().len());
        let shown = self.annotate.media.each_ref().map(fpl_app::media::EpisodeView::shown);
        with_shared(|s| {
            for (side, f) in shown.iter().enumerate() {
                let key = f.map(|((e, c, t), img)| (e.clone(), *c, *t, img.size[0], img.size[1]));
                if s.status.shown[side] != key {
                    s.shown_rgb[side] = f
                        .map(|(_, img)| img.pixels.iter().flat_map(|p| [p.r(), p.g(), p.b()]).collect())
                        .unwrap_or_default();
                    s.status.shown[side] = key;
                }
            }
            let st = &mut s.status;
            st.frames += 1;
            if st.first_frame_ms.is_none() {
                st.first_frame_ms = Some(performance_now());
            }
            st.renderer = self.renderer;
            st.bundle.clone_from(&self.bundle_id);
            st.episodes = episodes;
            st.view = if self.tab == Tab::Annotate { "annotate".into() } else { "inspect".into() };
            st.pair = pair;
            st.rows = rows;
            st.pairs_here = pairs_here;
            st.restored = self.restored;
            st.curve_axes = curve_axes;
            st.note.clone_from(&self.note);
        });
    }
}

impl eframe::App for WebApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        if self.tab == Tab::Annotate
            && let Some(ws) = &mut self.workspace
        {
            self.annotate.keys(&ctx, ws);
        }
        egui::Panel::top("fpl_web_top").show(ui, |ui| self.top_bar_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| self.central_ui(ui));
        self.persist_draft();
        self.publish_status();
    }
}
