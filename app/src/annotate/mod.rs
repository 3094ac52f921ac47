//! The Annotate view: episodes A and B side by side in 3D on one timeline, typed axis rows with
//! autocomplete and synonym suggestions, one key per verdict, optional marks of where it happened,
//! submit, undo and skip.

#[cfg(feature = "native")]
pub mod annotators_ui;
mod axes_ui;
mod keys;
mod marks_ui;
mod pair_ui;
pub mod session;
pub mod timeline;

pub use session::{AxisRow, CurrentPair, Draft, QueueMode, Session};
pub use timeline::Timeline;

use std::collections::HashSet;

use fpl_core::data::Episode;
use poll_promise::Promise;
use serde::{Deserialize, Serialize};

use crate::render::OrbitCamera;
use crate::store_worker::{StoreEvent, StoreReply};
use crate::synonyms::Suggestion;
#[cfg(feature = "native")]
use crate::synonyms::SynonymWorker;
use crate::workspace::Workspace;

type PairLoad = Promise<Result<(Episode, Episode), String>>;

/// State of the Annotate view; the settings part is restored between runs.
#[derive(Serialize, Deserialize)]
#[serde(default)]
#[allow(clippy::struct_excessive_bools, reason = "independent checkboxes and flags of the view")]
pub struct AnnotateView {
    pub annotator: String,
    pub blind: bool,
    pub queue_mode: QueueMode,
    pub link_cameras: bool,
    /// Offer pairs this annotator already labelled again (for re-labelling studies).
    pub allow_repeats: bool,
    pub camera_a: OrbitCamera,
    pub camera_b: OrbitCamera,
    pub timeline: Timeline,
    /// The unsubmitted pair of the last run, restored when its project opens again.
    pub draft: Option<Draft>,
    #[serde(skip)]
    pub session: Session,
    #[serde(skip)]
    episodes: Option<(Episode, Episode)>,
    /// Episode A's and B's camera pick and frame (imported datasets).
    #[serde(skip)]
    pub media: [crate::media::EpisodeView; 2],
    #[serde(skip)]
    loading: Option<PairLoad>,
    /// The last problem or confirmation shown in the view (error = true).
    #[serde(skip)]
    pub message: Option<(bool, String)>,
    #[cfg(feature = "native")]
    #[serde(skip)]
    synonyms: Option<SynonymWorker>,
    #[serde(skip)]
    suggestion: Option<Suggestion>,
    #[serde(skip)]
    asked: HashSet<String>,
    #[serde(skip)]
    pub queue_empty: bool,
    #[serde(skip)]
    focus_row: Option<usize>,
    #[serde(skip)]
    fixed_seed: Option<u64>,
    /// Where the last frame drew the marks strip (tests click on it here).
    #[serde(skip)]
    marks_strip: Option<egui::Rect>,
}

impl Default for AnnotateView {
    fn default() -> Self {
        let user = std::env::var("USER").unwrap_or_else(|_| "annotator".to_owned());
        Self {
            annotator: format!("human:{user}"),
            blind: true,
            queue_mode: QueueMode::Random,
            link_cameras: true,
            allow_repeats: false,
            camera_a: OrbitCamera::default(),
            camera_b: OrbitCamera::default(),
            timeline: Timeline::default(),
            draft: None,
            session: Session::new(0),
            episodes: None,
            media: Default::default(),
            loading: None,
            message: None,
            #[cfg(feature = "native")]
            synonyms: None,
            suggestion: None,
            asked: HashSet::new(),
            queue_empty: false,
            focus_row: None,
            fixed_seed: None,
            marks_strip: None,
        }
    }
}

fn row_id(i: usize) -> egui::Id {
    egui::Id::unique(("fpl_axis_row", i))
}

impl AnnotateView {
    /// Fixes the seed of the pair queue (tests, benchmarks); otherwise the clock seeds it.
    pub fn fix_seed(&mut self, seed: u64) {
        self.fixed_seed = Some(seed);
    }

    /// A project was opened: restore its draft or show the first pair.
    pub fn on_opened(&mut self, ws: &Workspace, ctx: &egui::Context) {
        let prefill = self.session.prefill();
        self.session = Session::new(self.fixed_seed.unwrap_or_else(fpl_core::data::now_unix_ms));
        self.episodes = None;
        self.loading = None;
        self.queue_empty = false;
        self.message = None;
        let draft = match self.draft.take() {
            Some(d) if d.project == ws.root() => Some(d),
            other => {
                self.draft = other;
                None
            }
        };
        match draft {
            // A draft of a pair that was submitted after the draft was written is not shown again.
            Some(d)
                if ws.project.episode_meta(&d.a).is_some()
                    && ws.project.episode_meta(&d.b).is_some()
                    && !ws.done_pairs(&self.annotator).contains(&fpl_core::oracle::sampler_key(&d.a, &d.b)) =>
            {
                self.session.start_pair(d.a, d.b, d.rows);
                self.message = Some((false, "Restored the unsubmitted pair of the last session".into()));
                self.load_current(ws, ctx);
            }
            _ => self.next_pair(ws, ctx, prefill),
        }
    }

    fn next_pair(&mut self, ws: &Workspace, ctx: &egui::Context, rows: Vec<AxisRow>) {
        let pool: Vec<String> = ws.project.episodes().iter().map(|m| m.id.clone()).collect();
        let done = if self.allow_repeats { HashSet::new() } else { ws.done_pairs(&self.annotator) };
        let scores = ws.scores.as_deref();
        if let Some((a, b)) = self.session.next_pair(&pool, &done, self.queue_mode, scores) {
            self.session.start_pair(a, b, rows);
            self.queue_empty = false;
            self.load_current(ws, ctx);
        } else {
            self.session.pair = None;
            self.session.rows = rows;
            self.session.tidy_rows();
            self.episodes = None;
            self.queue_empty = true;
        }
        self.timeline.t_steps = 0.0;
    }

    fn load_current(&mut self, ws: &Workspace, ctx: &egui::Context) {
        let Some(p) = &self.session.pair else { return };
        let (a, b, source) = (p.a.clone(), p.b.clone(), ws.episodes.clone());
        self.episodes = None;
        self.loading = Some(crate::background::spawn("fpl-load-pair", ctx, move || {
            let ea = source.load(&a)?;
            Ok((ea, source.load(&b)?))
        }));
    }

    /// True while the pair's episodes are being read. A pair that has been read but not yet taken
    /// (the view takes it when it is next shown) is not loading: the app is not busy because of it.
    pub fn is_loading(&self) -> bool {
        self.loading.as_ref().is_some_and(|p| p.ready().is_none())
    }

    /// Where the last frame drew the marks strip: lane A the top half, lane B the bottom half.
    pub fn marks_strip(&self) -> Option<egui::Rect> {
        self.marks_strip
    }

    /// The episodes on screen, once loaded.
    pub fn episodes(&self) -> Option<&(Episode, Episode)> {
        self.episodes.as_ref()
    }

    /// Takes what the store worker answered.
    pub fn on_store_reply(&mut self, reply: &StoreReply, ws: &Workspace, ctx: &egui::Context) {
        match &reply.event {
            StoreEvent::Appended(Ok(p)) => {
                self.message = Some((false, format!("Saved {} ({} labels)", p.id, p.labels.len())));
            }
            StoreEvent::Appended(Err((pair, e))) => {
                // Nothing typed is lost: the pair comes back with its verdicts.
                self.session.restore(pair);
                self.message =
                    Some((true, format!("not saved: {e}. The pair is back on screen; press Enter to retry.")));
                self.load_current(ws, ctx);
            }
            StoreEvent::Retracted(Ok(Some(p))) => {
                // The undone pair replaces the one on screen (which goes back to the queue).
                self.session.restore(p);
                self.message = Some((false, format!("Undid {}: fix the verdicts and press Enter", p.id)));
                self.load_current(ws, ctx);
            }
            StoreEvent::Retracted(Ok(None)) => self.message = Some((false, "Nothing to undo".into())),
            StoreEvent::Retracted(Err(e)) => self.message = Some((true, format!("undo failed: {e}"))),
            StoreEvent::Reloaded(_) => {}
        }
    }

    /// Submits the current pair (Enter).
    pub fn submit(&mut self, ws: &mut Workspace, ctx: &egui::Context) {
        match self.session.record(&self.annotator) {
            Ok(mut record) => {
                record.content = ws.project.content_of(&record.a, &record.b);
                if let Err(e) = ws.store.append(record.clone()) {
                    self.message = Some((true, e));
                    return;
                }
                self.session.count_submitted(&record);
                let prefill = self.session.prefill();
                self.next_pair(ws, ctx, prefill);
            }
            Err(e) => self.message = Some((true, e)),
        }
    }

    /// Skips the current pair for this session (N).
    pub fn skip(&mut self, ws: &Workspace, ctx: &egui::Context) {
        self.session.skip();
        let prefill = self.session.prefill();
        self.next_pair(ws, ctx, prefill);
    }

    /// Retracts the annotator's last submission in the store (Ctrl+Z); the pair comes back.
    pub fn undo(&mut self, ws: &mut Workspace) {
        if let Err(e) = ws.store.retract_last(&self.annotator) {
            self.message = Some((true, e));
        }
    }

    /// Keeps the unsubmitted pair as a draft (called when the window closes).
    pub fn keep_draft(&mut self, ws: Option<&Workspace>) {
        let Some(ws) = ws else { return };
        // Pre-filled axes alone are not work; a verdict is.
        let touched = self.session.rows.iter().any(|r| r.verdict.is_some());
        self.draft = match &self.session.pair {
            Some(p) if touched => {
                Some(Draft { project: ws.root_buf(), a: p.a.clone(), b: p.b.clone(), rows: self.session.rows.clone() })
            }
            // Another project's draft stays until that project is opened again.
            _ => self.draft.take().filter(|d| d.project != ws.root()),
        };
    }

    fn pair_len(&self) -> usize {
        self.episodes.as_ref().map_or(0, |(a, b)| a.meta.len.max(b.meta.len))
    }

    fn poll(&mut self, ui: &egui::Ui) {
        if let Some(p) = self.loading.take() {
            match p.try_take() {
                Ok(Ok(eps)) => {
                    self.episodes = Some(eps);
                    self.session.mark_shown(ui.input(|i| i.time));
                }
                Ok(Err(e)) => self.message = Some((true, format!("cannot show this pair: {e}. Press N to skip it."))),
                Err(p) => self.loading = Some(p),
            }
        }
        #[cfg(feature = "native")]
        if let Some(w) = &self.synonyms {
            for answer in w.poll() {
                match answer {
                    Ok(s) => self.suggestion = Some(s),
                    Err(e) => self.message = Some((false, e)),
                }
            }
        }
    }

    fn ask_synonym(&mut self, ctx: &egui::Context, ws: &Workspace, text: &str) {
        let t = fpl_core::axes::normalize(text);
        if t.is_empty() || !self.asked.insert(t.clone()) {
            return;
        }
        let vocab: Vec<String> = ws.vocabulary().iter().map(|(v, _)| v.clone()).collect();
        if vocab.contains(&t) || vocab.is_empty() {
            return;
        }
        #[cfg(feature = "native")]
        self.synonyms.get_or_insert_with(|| SynonymWorker::spawn(ctx.clone())).ask(&t, vocab);
        #[cfg(not(feature = "native"))]
        let _ = ctx; // the web build has no sentence encoder: no synonym suggestions
    }

    /// Draws the view.
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: &mut Workspace) {
        self.poll(ui);
        egui::Panel::right("fpl_annotate_side").default_size(360.0).min_size(320.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui, ws));
        });
        egui::CentralPanel::default().show(ui, |ui| self.pair_ui(ui, ws));
    }
}
