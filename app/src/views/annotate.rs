//! The Annotate view: episodes A and B side by side in 3D on one timeline, typed axis rows with
//! autocomplete and synonym suggestions, one key per verdict, submit, undo and skip.

use std::collections::HashSet;
use std::sync::Arc;

use fpl_core::data::{Episode, EpisodeMeta, Verdict};
use poll_promise::Promise;
use serde::{Deserialize, Serialize};

use crate::annotate::{AxisRow, Draft, QueueMode, Session, Timeline};
use crate::render::{OrbitCamera, episode_frame, scene_view_ui};
use crate::store_worker::{StoreEvent, StoreReply};
use crate::synonyms::{Suggestion, SynonymWorker};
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
    #[serde(skip)]
    loading: Option<PairLoad>,
    /// The last problem or confirmation shown in the view (error = true).
    #[serde(skip)]
    pub message: Option<(bool, String)>,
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
            loading: None,
            message: None,
            synonyms: None,
            suggestion: None,
            asked: HashSet::new(),
            queue_empty: false,
            focus_row: None,
            fixed_seed: None,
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
            Some(d) if ws.project.episode_meta(&d.a).is_some() && ws.project.episode_meta(&d.b).is_some() => {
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
        let (a, b, project, ctx) = (p.a.clone(), p.b.clone(), Arc::clone(&ws.project), ctx.clone());
        self.episodes = None;
        self.loading = Some(Promise::spawn_thread("fpl-load-pair", move || {
            let load = |id: &str| project.load_episode(id).map_err(|e| format!("episode {id}: {e}"));
            let out = load(&a).and_then(|ea| Ok((ea, load(&b)?)));
            ctx.request_repaint();
            out
        }));
    }

    /// True while the pair's episodes are being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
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
            StoreEvent::Appended(Err(e)) => {
                self.message = Some((true, format!("not saved: {e}")));
            }
            StoreEvent::Retracted(Ok(Some(p))) => {
                // Keep the unsubmitted pair on screen as a draft next time? The undone pair wins:
                // the annotator asked for it back.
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
            Ok(record) => {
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

    /// Handles the view's keys; call before any widget of the frame is drawn, so Tab and the
    /// arrows move between axis rows instead of between widgets.
    pub fn keys(&mut self, ctx: &egui::Context, ws: &mut Workspace) {
        use egui::{Key, Modifiers};
        if ctx.text_edit_focused() {
            // Tab in an axis field: leave it for the next row (Enter or Escape just leave it).
            let focused = ctx.memory(egui::Memory::focused);
            let row = (0..self.session.rows.len()).find(|&i| Some(row_id(i)) == focused);
            if let Some(i) = row {
                let (next, prev) = ctx.input_mut(|inp| {
                    (inp.consume_key(Modifiers::NONE, Key::Tab), inp.consume_key(Modifiers::SHIFT, Key::Tab))
                });
                if next || prev {
                    ctx.memory_mut(|m| {
                        m.move_focus(egui::FocusDirection::None);
                        m.surrender_focus(row_id(i));
                    });
                    let n = self.session.rows.len();
                    self.session.selected = if next { (i + 1) % n } else { (i + n - 1) % n };
                }
            }
            return;
        }
        let now = ctx.input(|i| i.time);
        let (mut verdict, mut moved, mut submit, mut skip, mut undo, mut play, mut step, mut edit) =
            (None, 0i64, false, false, false, false, 0i64, false);
        ctx.input_mut(|i| {
            for (key, v) in [(Key::Num1, Verdict::A), (Key::Num2, Verdict::Equal), (Key::Num3, Verdict::B)] {
                if i.consume_key(Modifiers::NONE, key) {
                    verdict = Some(v);
                }
            }
            if i.consume_key(Modifiers::COMMAND, Key::Z) {
                undo = true;
            }
            for (m, key, d) in [
                (Modifiers::NONE, Key::ArrowDown, 1),
                (Modifiers::NONE, Key::ArrowUp, -1),
                (Modifiers::NONE, Key::Tab, 1),
                (Modifiers::SHIFT, Key::Tab, -1),
            ] {
                if i.consume_key(m, key) {
                    moved += d;
                }
            }
            submit = i.consume_key(Modifiers::NONE, Key::Enter);
            skip = i.consume_key(Modifiers::NONE, Key::N);
            play = i.consume_key(Modifiers::NONE, Key::Space);
            edit = i.consume_key(Modifiers::NONE, Key::E) || i.consume_key(Modifiers::NONE, Key::F2);
            if i.consume_key(Modifiers::NONE, Key::Comma) {
                step -= 1;
            }
            if i.consume_key(Modifiers::NONE, Key::Period) {
                step += 1;
            }
        });
        if moved != 0 {
            // The keys are ours: egui must not move the widget focus as well.
            ctx.memory_mut(|m| m.move_focus(egui::FocusDirection::None));
            let n = self.session.rows.len() as i64;
            self.session.selected = (self.session.selected as i64 + moved).rem_euclid(n.max(1)) as usize;
        }
        if let Some(v) = verdict {
            let row = self.session.selected;
            self.session.set_verdict(row, v, now);
        }
        let len = self.pair_len();
        if play {
            self.timeline.toggle(len);
        }
        if step != 0 {
            self.timeline.step_by(step, len);
        }
        if edit {
            self.focus_row = Some(self.session.selected);
        }
        if undo {
            self.undo(ws);
        } else if submit {
            self.submit(ws, ctx);
        } else if skip {
            self.skip(ws, ctx);
        }
    }

    fn pair_len(&self) -> usize {
        self.episodes.as_ref().map_or(0, |(a, b)| a.meta.len.max(b.meta.len))
    }

    fn poll(&mut self, ui: &egui::Ui, ws: &Workspace) {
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
        if let Some(w) = &self.synonyms {
            for answer in w.poll() {
                match answer {
                    Ok(s) => self.suggestion = Some(s),
                    Err(e) => self.message = Some((false, e)),
                }
            }
        }
        let _ = ws;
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
        self.synonyms.get_or_insert_with(|| SynonymWorker::spawn(ctx.clone())).ask(&t, vocab);
    }

    /// Draws the view.
    pub fn ui(&mut self, ui: &mut egui::Ui, ws: &mut Workspace) {
        self.poll(ui, ws);
        egui::Panel::right("fpl_annotate_side").default_size(360.0).min_size(320.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui, ws));
        });
        egui::CentralPanel::default().show(ui, |ui| self.pair_ui(ui, ws));
    }

    fn header_ui(&self, ui: &mut egui::Ui, side: &str, meta: Option<&EpisodeMeta>) {
        ui.horizontal(|ui| {
            ui.strong(side);
            let Some(m) = meta else {
                ui.weak("loading...");
                return;
            };
            ui.label(format!("{} steps", m.len));
            if self.blind {
                ui.weak("(blind: outcome hidden)");
            } else {
                ui.label(&m.id);
                ui.label(format!("{:?}", m.source).to_lowercase());
                ui.label(if m.success { "success" } else { "no success" });
                if !m.mode.is_empty() {
                    ui.label(format!("mode {}", m.mode));
                }
            }
        });
    }

    fn pair_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        if let Some((true, msg)) = &self.message {
            ui.colored_label(ui.visuals().error_fg_color, msg);
        }
        if self.queue_empty {
            super::empty_state_ui(ui, "No pairs left", "Every pair of this project is labelled by this annotator.");
            return;
        }
        let scene = match &ws.scene {
            Ok(s) => Arc::clone(s),
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
                return;
            }
        };
        let len = self.pair_len();
        let dt = f64::from(ui.input(|i| i.stable_dt).min(0.1));
        self.timeline.advance(dt, len);
        if self.timeline.playing {
            ui.ctx().request_repaint();
        }
        let t = self.timeline.step();
        let metas = self.session.pair.as_ref().map(|p| (ws.project.episode_meta(&p.a), ws.project.episode_meta(&p.b)));
        let (meta_a, meta_b) = metas.unwrap_or((None, None));
        let gap = ui.spacing().item_spacing.x;
        let w = ((ui.available_width() - gap) / 2.0).max(50.0);
        // Views about as tall as wide, at most.
        let h = (ui.available_height() - 64.0).min(w * 0.9).max(80.0);
        ui.horizontal(|ui| {
            for (side, meta, idx) in [("A", meta_a, 0usize), ("B", meta_b, 1)] {
                ui.vertical(|ui| {
                    ui.set_width(w);
                    self.header_ui(ui, side, meta);
                    let frame = self
                        .episodes
                        .as_ref()
                        .map(|(a, b)| episode_frame(&scene, if idx == 0 { a } else { b }, t))
                        .unwrap_or_default();
                    let camera = if idx == 0 || self.link_cameras { &mut self.camera_a } else { &mut self.camera_b };
                    scene_view_ui(ui, 1 + idx as u64, frame, camera, egui::vec2(w, h));
                });
            }
        });
        self.timeline.ui(ui, len);
        ui.horizontal(|ui| {
            if ui.checkbox(&mut self.link_cameras, "Link cameras").changed() && self.link_cameras {
                self.camera_b = self.camera_a;
            }
            ui.checkbox(&mut self.blind, "Blind (hide outcome)");
            ui.weak("drag: orbit, right-drag: pan, scroll: zoom, double-click: reset");
        });
    }

    fn side_ui(&mut self, ui: &mut egui::Ui, ws: &mut Workspace) {
        let ctx = ui.ctx().clone();
        ui.heading("Axes");
        match &self.session.pair {
            Some(p) if !self.blind => ui.weak(format!("A = {}, B = {}", p.a, p.b)),
            Some(_) => ui.weak("A vs B (names hidden in blind mode)"),
            None => ui.weak("no pair"),
        };
        let now = ui.input(|i| i.time);
        if let Some(shown) = self.session.pair.as_ref().and_then(|p| p.shown_at) {
            ui.weak(format!("on screen for {:.0} s (each verdict's time is recorded)", (now - shown).max(0.0)));
            ui.ctx().request_repaint_after(std::time::Duration::from_secs(1));
        }
        let mut verdicts = Vec::new();
        let mut committed = None;
        let mut remove = None;
        let focus = self.focus_row.take();
        let n_rows = self.session.rows.len();
        for (i, row) in self.session.rows.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                let selected = i == self.session.selected;
                let number = format!("{}.", i + 1);
                let marker = if selected { format!("> {number}") } else { format!("  {number}") };
                let label = ui.label(egui::RichText::new(marker).monospace().strong());
                let edit = egui::TextEdit::singleline(&mut row.text)
                    .id(row_id(i))
                    .hint_text(if row.verdict.is_none() && i + 1 == n_rows { "type an axis" } else { "" })
                    .desired_width(150.0);
                let r = ui.add(edit).labelled_by(label.id);
                if focus == Some(i) {
                    r.request_focus();
                }
                if r.gained_focus() || r.clicked() {
                    self.session.selected = i;
                }
                if r.lost_focus() {
                    committed = Some(i);
                }
                for (v, label, key) in [(Verdict::A, "A", "1"), (Verdict::Equal, "=", "2"), (Verdict::B, "B", "3")] {
                    let on = row.verdict == Some(v);
                    if ui.selectable_label(on, label).on_hover_text(format!("{} (key {key})", v.as_str())).clicked() {
                        verdicts.push((i, v));
                    }
                }
                if !row.text.is_empty() && ui.small_button("x").on_hover_text("Remove this axis").clicked() {
                    remove = Some(i);
                }
            });
        }
        for (i, v) in verdicts {
            self.session.selected = i;
            self.session.set_verdict(i, v, now);
        }
        if let Some(i) = remove {
            self.session.rows.remove(i);
        }
        self.session.tidy_rows();
        if let Some(i) = committed
            && let Some(text) = self.session.rows.get(i).map(|r| r.text.clone())
        {
            self.ask_synonym(&ctx, ws, &text);
        }
        self.suggestions_ui(ui, ws);
        ui.add_space(6.0);
        ui.horizontal(|ui| {
            if ui.button("Submit (Enter)").clicked() {
                self.submit(ws, &ctx);
            }
            if ui.button("Skip (N)").clicked() {
                self.skip(ws, &ctx);
            }
            if ui.button("Undo (Ctrl+Z)").clicked() {
                self.undo(ws);
            }
        });
        // Errors show above the episodes; notes here.
        if let Some((false, msg)) = &self.message {
            ui.label(msg);
        }
        ui.separator();
        ui.label(format!("{} pairs, {} labels this session", self.session.pairs_done, self.session.labels_done));
        if ws.store.pending() > 0 {
            ui.weak(format!("saving {}...", ws.store.pending()));
        }
        ui.separator();
        ui.horizontal(|ui| {
            let label = ui.label("Annotator");
            ui.add(egui::TextEdit::singleline(&mut self.annotator).desired_width(140.0)).labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            ui.label("Queue");
            ui.radio_value(&mut self.queue_mode, QueueMode::Random, "Random");
            let r = ui.add_enabled(
                ws.scores.is_some(),
                egui::RadioButton::new(self.queue_mode == QueueMode::MostUncertain, "Most uncertain"),
            );
            if r.clicked() {
                self.queue_mode = QueueMode::MostUncertain;
            }
            r.on_disabled_hover_text("Needs a trained reward model (fpl reward train)");
        });
        ui.checkbox(&mut self.allow_repeats, "Offer pairs I already labelled");
        ui.separator();
        ui.weak(
            "Keys: 1 = A, 2 = Equal, 3 = B for the selected row; Up/Down or Tab: row; E: edit the row; \
             Enter: submit; Ctrl+Z: undo; N: skip; Space: play; , and .: frame step",
        );
    }

    fn suggestions_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let sel = self.session.selected;
        let Some(text) = self.session.rows.get(sel).map(|r| fpl_core::axes::normalize(&r.text)) else { return };
        if let Some(s) = self.suggestion.clone()
            && fpl_core::axes::normalize(&s.typed) == text
            && let Some((known, sim)) = &s.known
        {
            ui.horizontal_wrapped(|ui| {
                ui.label(format!("'{}' looks like your axis '{known}' ({sim:.2}) - use it?", s.typed));
                if ui.button(format!("Use '{known}'")).clicked() {
                    self.session.rows[sel].text.clone_from(known);
                    self.suggestion = None;
                }
                if ui.button("Keep").clicked() {
                    self.suggestion = None;
                }
            });
        }
        let vocab = ws.vocabulary();
        let used: HashSet<String> = self.session.rows.iter().map(|r| fpl_core::axes::normalize(&r.text)).collect();
        let mut matches: Vec<&(String, usize)> =
            vocab.iter().filter(|(v, _)| !used.contains(v) && (text.is_empty() || v.contains(&text))).collect();
        matches.sort_by_key(|(v, _)| !v.starts_with(&text));
        if matches.is_empty() {
            return;
        }
        ui.horizontal_wrapped(|ui| {
            ui.weak(if text.is_empty() { "Your axes:" } else { "Known:" });
            for (v, n) in matches.into_iter().take(8) {
                if ui.small_button(format!("{v} ({n})")).clicked() {
                    self.session.rows[sel].text.clone_from(v);
                    self.session.tidy_rows();
                }
            }
        });
    }
}
