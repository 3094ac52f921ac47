//! The Annotate view's keys: verdicts, rows, marks, submit, undo, skip and playback.

use fpl_core::data::{Side, Verdict};

use super::{AnnotateView, row_id};
use crate::workspace::Workspace;

impl AnnotateView {
    /// Handles the view's keys; call before any widget of the frame is drawn, so Tab and the
    /// arrows move between axis rows instead of between widgets.
    pub fn keys(&mut self, ctx: &egui::Context, ws: &mut Workspace) {
        use egui::{Key, Modifiers};
        if ctx.text_edit_focused() {
            // Tab in an axis field: leave it for the next row (Enter or Escape just leave it).
            let focused = ctx.memory(egui::Memory::focused);
            let row = (0..self.session.rows.len()).find(|&i| Some(row_id(i)) == focused);
            if let Some(i) = row {
                // Shift+Tab first: a plain-Tab pattern also matches with Shift held.
                let (prev, next) = ctx.input_mut(|inp| {
                    (inp.consume_key(Modifiers::SHIFT, Key::Tab), inp.consume_key(Modifiers::NONE, Key::Tab))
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
        let (mut mark, mut unmark, mut close, mut clear) = (None, false, false, false);
        ctx.input_mut(|i| {
            for (key, v) in [(Key::Num1, Verdict::A), (Key::Num2, Verdict::Equal), (Key::Num3, Verdict::B)] {
                if i.consume_key(Modifiers::NONE, key) {
                    verdict = Some(v);
                }
            }
            clear = i.consume_key(Modifiers::NONE, Key::Num0);
            if i.consume_key(Modifiers::COMMAND, Key::Z) {
                undo = true;
            }
            for (m, key, d) in [
                (Modifiers::NONE, Key::ArrowDown, 1),
                (Modifiers::NONE, Key::ArrowUp, -1),
                // Shift+Tab before Tab: a plain-Tab pattern also matches with Shift held.
                (Modifiers::SHIFT, Key::Tab, -1),
                (Modifiers::NONE, Key::Tab, 1),
            ] {
                moved += d * i.count_and_consume_key(m, key) as i64;
            }
            // Shift+M first: a plain-M pattern also matches with Shift held.
            if i.consume_key(Modifiers::SHIFT, Key::M) {
                mark = Some(Side::B);
            } else if i.consume_key(Modifiers::NONE, Key::M) {
                mark = Some(Side::A);
            }
            unmark = i.consume_key(Modifiers::NONE, Key::Backspace) || i.consume_key(Modifiers::NONE, Key::Delete);
            close = i.consume_key(Modifiers::NONE, Key::Escape);
            submit = i.consume_key(Modifiers::NONE, Key::Enter);
            skip = i.consume_key(Modifiers::NONE, Key::N);
            play = i.consume_key(Modifiers::NONE, Key::Space);
            edit = i.consume_key(Modifiers::NONE, Key::E) || i.consume_key(Modifiers::NONE, Key::F2);
            // Every press counts: a slow frame (a software renderer, a busy page) can get
            // several presses of the same key, and `consume_key` takes them all as one.
            step -= i.count_and_consume_key(Modifiers::NONE, Key::Comma) as i64;
            step += i.count_and_consume_key(Modifiers::NONE, Key::Period) as i64;
        });
        if moved != 0 {
            // The keys are ours: egui must not move the widget focus as well.
            ctx.memory_mut(|m| m.move_focus(egui::FocusDirection::None));
            let n = self.session.rows.len() as i64;
            self.session.selected = (self.session.selected as i64 + moved).rem_euclid(n.max(1)) as usize;
            self.session.open_mark = None;
        }
        if let Some(side) = mark {
            self.mark_here(side);
        }
        if unmark {
            let row = self.session.selected;
            let last = self.session.rows.get(row).map_or(0, |r| r.marks.len());
            if last > 0 {
                self.session.remove_mark(row, last - 1);
            }
        }
        if close {
            self.session.open_mark = None;
        }
        if let Some(v) = verdict {
            let row = self.session.selected;
            self.session.set_verdict(row, v, now);
        }
        if clear {
            self.session.clear_verdict(self.session.selected);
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
}
