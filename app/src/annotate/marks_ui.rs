//! Marks in the Annotate view: "this is where it happened" on the selected axis row, put by key
//! (M for episode A, Shift+M for B, the same key again ends a span) or by a click on the marks
//! strip under the timeline, shown there as ticks in each row's colour, removed by a right click
//! on a tick, Backspace, or the row's mark buttons in the side panel.

use fpl_core::data::{Mark, Side};

use super::AnnotateView;
use crate::views::axis_color;

/// Height of one lane (A or B) of the marks strip.
const LANE: f32 = 14.0;

/// "A 123" or "B 40-52".
pub fn mark_text(m: &Mark) -> String {
    let side = if m.side == Side::A { "A" } else { "B" };
    match m.span() {
        (s, e) if s == e => format!("{side} {s}"),
        (s, e) => format!("{side} {s}-{e}"),
    }
}

impl AnnotateView {
    /// The length of episode `side` of the pair on screen (0 before it is loaded).
    fn side_len(&self, side: Side) -> usize {
        self.episodes.as_ref().map_or(0, |(a, b)| if side == Side::A { a.meta.len } else { b.meta.len })
    }

    /// Puts the current step of episode `side` (the frame it shows) on the selected row.
    pub(super) fn mark_here(&mut self, side: Side) {
        if self.episodes.is_none() {
            return;
        }
        let step = self.timeline.step().min(self.side_len(side));
        self.put_mark(self.session.selected, side, step);
    }

    fn put_mark(&mut self, row: usize, side: Side, step: usize) {
        if let Err(e) = self.session.mark(row, side, step) {
            self.message = Some((true, e));
        }
    }

    /// The marks strip: a lane for A and one for B across the pair's length, every row's marks as
    /// ticks (the selected row's taller), the current step as a line. A click on a lane marks that
    /// step on the selected row and moves the timeline there; a right click removes the nearest
    /// tick of the selected row.
    pub(super) fn marks_strip_ui(&mut self, ui: &mut egui::Ui, len: usize) {
        let width = ui.available_width();
        let (rect, response) = ui.allocate_exact_size(egui::vec2(width, 2.0 * LANE + 2.0), egui::Sense::click());
        let response = response.on_hover_text(
            "Marks of the selected row: click a lane (or press M / Shift+M) to mark where it happened on A \
             or B; the same again ends a span; right-click a tick to remove it",
        );
        self.marks_strip = Some(rect);
        let painter = ui.painter_at(rect);
        let visuals = ui.visuals();
        let x_of = |step: f32| rect.left() + 18.0 + (rect.width() - 20.0) * step / len.max(1) as f32;
        let step_of = |x: f32| (((x - rect.left() - 18.0) / (rect.width() - 20.0)) * len.max(1) as f32).round();
        let lanes = [(Side::A, "A"), (Side::B, "B")];
        for (k, (side, name)) in lanes.iter().enumerate() {
            let lane = egui::Rect::from_min_size(
                egui::pos2(rect.left(), rect.top() + k as f32 * (LANE + 2.0)),
                egui::vec2(rect.width(), LANE),
            );
            painter.rect_filled(lane.with_min_x(x_of(0.0)), 2.0, visuals.extreme_bg_color);
            let font = egui::FontId::monospace(10.0);
            painter.text(lane.left_center(), egui::Align2::LEFT_CENTER, *name, font, visuals.weak_text_color());
            let side_end = x_of(self.side_len(*side) as f32);
            painter.vline(side_end, lane.y_range(), egui::Stroke::new(1.0, visuals.weak_text_color()));
            for (i, row) in self.session.rows.iter().enumerate() {
                let selected = i == self.session.selected;
                let color = axis_color(i);
                let (h, w) = if selected { (LANE, 2.5) } else { (LANE * 0.7, 2.0) };
                let y = egui::Rangef::new(lane.bottom() - h, lane.bottom());
                for m in row.marks.iter().filter(|m| m.side == *side) {
                    let (s, e) = m.span();
                    if e > s {
                        let span = egui::Rect::from_x_y_ranges(x_of(s as f32)..=x_of(e as f32), y);
                        painter.rect_filled(span, 1.0, color.gamma_multiply(0.45));
                    }
                    painter.vline(x_of(s as f32), y, egui::Stroke::new(w, color));
                    painter.vline(x_of(e as f32), y, egui::Stroke::new(w, color));
                }
            }
        }
        let cursor = x_of(self.timeline.step() as f32);
        painter.vline(cursor, rect.y_range(), egui::Stroke::new(1.5, visuals.strong_text_color()));
        let Some(pos) = response.interact_pointer_pos() else { return };
        let side = if pos.y < rect.top() + LANE + 1.0 { Side::A } else { Side::B };
        let step = step_of(pos.x).clamp(0.0, self.side_len(side) as f32) as usize;
        if response.clicked() && self.episodes.is_some() {
            self.timeline.playing = false;
            self.timeline.t_steps = step as f64;
            self.put_mark(self.session.selected, side, step);
        } else if response.secondary_clicked() {
            let row = self.session.selected;
            let nearest = self.session.rows.get(row).and_then(|r| {
                r.marks
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| m.side == side)
                    .map(|(j, m)| {
                        let (s, e) = m.span();
                        (j, (x_of(s as f32) - pos.x).abs().min((x_of(e as f32) - pos.x).abs()))
                    })
                    .filter(|(_, d)| *d <= 6.0)
                    .min_by(|x, y| x.1.total_cmp(&y.1))
            });
            if let Some((j, _)) = nearest {
                self.session.remove_mark(row, j);
            }
        }
    }
}

/// The marks of row `row` as buttons under it in the side panel; returns the one clicked (to be
/// removed). `open`: the side of the open span on this row, whose hint is shown.
pub fn row_marks_ui(ui: &mut egui::Ui, row: usize, marks: &[Mark], open: Option<Side>) -> Option<usize> {
    if marks.is_empty() {
        return None;
    }
    let mut remove = None;
    ui.horizontal_wrapped(|ui| {
        ui.add_space(28.0);
        ui.weak("marks");
        for (j, m) in marks.iter().enumerate() {
            let text = egui::RichText::new(format!("{} x", mark_text(m))).color(axis_color(row));
            if ui.small_button(text).on_hover_text("Remove this mark").clicked() {
                remove = Some(j);
            }
        }
        if let Some(side) = open {
            let key = if side == Side::A { "M" } else { "Shift+M" };
            ui.weak(format!("({key} again ends a span, Esc keeps the point)"));
        }
    });
    remove
}

#[cfg(test)]
mod tests {
    use fpl_core::data::{Mark, Side};

    #[test]
    fn marks_read_as_side_and_steps() {
        assert_eq!(super::mark_text(&Mark { side: Side::A, step: 123, end: None }), "A 123");
        assert_eq!(super::mark_text(&Mark { side: Side::B, step: 40, end: Some(52) }), "B 40-52");
    }
}
