//! The Annotate view's side panel: axis rows with verdict buttons, known-axis buttons, the synonym
//! question, submit/skip/undo, session progress and the queue settings.

use std::collections::HashSet;

use fpl_core::data::Verdict;

use super::marks_ui::row_marks_ui;
use super::{AnnotateView, row_id};
use crate::annotate::QueueMode;
use crate::views::axis_color;
use crate::workspace::Workspace;

impl AnnotateView {
    pub(super) fn side_ui(&mut self, ui: &mut egui::Ui, ws: &mut Workspace) {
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
        let mut unmark = None;
        let open = self.session.open_mark;
        let focus = self.focus_row.take();
        let n_rows = self.session.rows.len();
        for (i, row) in self.session.rows.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                let selected = i == self.session.selected;
                let number = format!("{}.", i + 1);
                let marker = if selected { format!("> {number}") } else { format!("  {number}") };
                let label = ui.label(egui::RichText::new(marker).monospace().strong().color(axis_color(i)));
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
                    let hint = if on { "click again to take it back (key 0)".to_owned() } else { format!("key {key}") };
                    if ui.selectable_label(on, label).on_hover_text(format!("{} ({hint})", v.as_str())).clicked() {
                        verdicts.push((i, (!on).then_some(v)));
                    }
                }
                if !row.text.is_empty() && ui.small_button("x").on_hover_text("Remove this axis").clicked() {
                    remove = Some(i);
                }
            });
            let open_here = open.filter(|(r, _)| *r == i).map(|(_, side)| side);
            if let Some(j) = row_marks_ui(ui, i, &row.marks, open_here) {
                unmark = Some((i, j));
            }
        }
        if let Some((i, j)) = unmark {
            self.session.remove_mark(i, j);
        }
        for (i, v) in verdicts {
            self.session.selected = i;
            match v {
                Some(v) => self.session.set_verdict(i, v, now),
                None => self.session.clear_verdict(i),
            }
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
            "Keys: 1 = A, 2 = Equal, 3 = B for the selected row (0 takes it back); Up/Down or Tab: row; E: edit the row; \
             M / Shift+M: mark this step on A / B for the row (again: end a span; Backspace: remove the \
             last; optional); Enter: submit; Ctrl+Z: undo; N: skip; Space: play; , and .: frame step",
        );
    }

    fn suggestions_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let sel = self.session.selected;
        let Some(text) = self.session.rows.get(sel).map(|r| fpl_core::axes::normalize(&r.text)) else { return };
        if let Some(s) = self.suggestion.clone()
            && fpl_core::axes::normalize(&s.typed) == text
            && let Some((known, sim)) = &s.known
        {
            let norm = fpl_core::axes::normalize(known);
            let users = ws.annotators().iter().filter(|p| p.per_axis.contains_key(&norm)).count();
            let by = if users > 1 { format!(" (used by {users} annotators)") } else { String::new() };
            ui.horizontal_wrapped(|ui| {
                ui.label(format!("'{}' looks like your axis '{known}'{by} ({sim:.2}) - use it?", s.typed));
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
