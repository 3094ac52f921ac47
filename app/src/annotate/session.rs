//! The annotation session without the UI: the axis rows of the current pair, verdict timing, the
//! marks ("this is where it happened") on a row, the pair record a submission writes, the pair queue (random or most-uncertain, never a pair twice)
//! and the session's counts.

use std::collections::{BTreeMap, HashSet};

use fpl_core::data::{AxisLabel, Mark, PairRecord, Side, Verdict, new_submission_id, now_unix_ms};
use fpl_core::oracle::{PairSampler, UncertaintySampler, UniformSampler, sampler_key};
use serde::{Deserialize, Serialize};

/// One typed axis of the current pair.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AxisRow {
    pub text: String,
    pub verdict: Option<Verdict>,
    /// Seconds it took to decide (set with the verdict).
    pub seconds: f32,
    /// Where it happened, on episode A or B (optional; travels with the label).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub marks: Vec<Mark>,
}

/// How the next pair is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum QueueMode {
    #[default]
    Random,
    /// The pairs the current reward model is least sure about.
    MostUncertain,
}

/// The pair on screen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurrentPair {
    pub a: String,
    pub b: String,
    pub started_unix_ms: u64,
    /// The submission id of this showing of the pair (kept when a failed submission comes back,
    /// so its retry is recognised).
    #[serde(default)]
    pub submission: String,
    /// UI time (s) when both episodes were first on screen; timers count from there.
    #[serde(skip)]
    pub shown_at: Option<f64>,
    /// UI time of the last verdict given.
    #[serde(skip)]
    pub last_decision_at: Option<f64>,
}

/// A pair and its rows, kept when the window closes before submitting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Draft {
    pub project: std::path::PathBuf,
    pub a: String,
    pub b: String,
    pub rows: Vec<AxisRow>,
}

/// The session state.
pub struct Session {
    pub rows: Vec<AxisRow>,
    pub selected: usize,
    pub pair: Option<CurrentPair>,
    /// Pairs and labels submitted in this session (undo takes them back).
    pub pairs_done: usize,
    pub labels_done: usize,
    /// Pairs skipped or submitted in this session (submissions count before the store confirms).
    pub seen: HashSet<(String, String)>,
    /// The row and side of the last mark while a second mark there would end it as a span.
    pub open_mark: Option<(usize, Side)>,
    uniform: UniformSampler,
    seed: u64,
}

impl Session {
    /// A session drawing pairs from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rows: vec![AxisRow::default()],
            selected: 0,
            pair: None,
            pairs_done: 0,
            labels_done: 0,
            seen: HashSet::new(),
            open_mark: None,
            uniform: UniformSampler::new(seed),
            seed,
        }
    }

    /// Keeps exactly one empty row at the end (where a new axis is typed).
    pub fn tidy_rows(&mut self) {
        while self.rows.len() >= 2
            && self.rows[self.rows.len() - 1].text.trim().is_empty()
            && self.rows[self.rows.len() - 2].text.trim().is_empty()
            && self.rows[self.rows.len() - 2].verdict.is_none()
        {
            self.rows.pop();
        }
        if self.rows.last().is_none_or(|r| !r.text.trim().is_empty()) {
            self.rows.push(AxisRow::default());
        }
        self.selected = self.selected.min(self.rows.len() - 1);
    }

    /// Shows the pair `a`, `b` with `rows` (the previous pair's axes, verdicts cleared, or a draft).
    pub fn start_pair(&mut self, a: String, b: String, rows: Vec<AxisRow>) {
        self.pair = Some(CurrentPair {
            a,
            b,
            started_unix_ms: now_unix_ms(),
            submission: new_submission_id(),
            shown_at: None,
            last_decision_at: None,
        });
        self.rows = rows;
        self.selected = 0;
        self.open_mark = None;
        self.tidy_rows();
    }

    /// The rows of the next pair: the same axes, no verdicts.
    pub fn prefill(&self) -> Vec<AxisRow> {
        self.rows
            .iter()
            .filter(|r| !r.text.trim().is_empty())
            .map(|r| AxisRow { text: r.text.clone(), ..AxisRow::default() })
            .collect()
    }

    /// Puts `step` of episode `side` on row `row` ("this is where it happened"). Right after a
    /// mark on the same row and side, a second one at another step ends it as a span (the two
    /// steps in order); at the same step it only closes it. A row holds at most
    /// [`Mark::MAX_PER_LABEL`] marks; the error says so.
    pub fn mark(&mut self, row: usize, side: Side, step: usize) -> Result<(), String> {
        let Some(r) = self.rows.get_mut(row) else { return Err("no such row".into()) };
        if self.open_mark == Some((row, side))
            && let Some(last) = r.marks.last_mut()
            && last.side == side
            && last.end.is_none()
        {
            if step != last.step {
                let (first, end) = (last.step.min(step), last.step.max(step));
                *last = Mark { side, step: first, end: Some(end) };
            }
            self.open_mark = None;
            return Ok(());
        }
        if r.marks.len() >= Mark::MAX_PER_LABEL {
            return Err(format!("row {} has {} marks already, the most a label carries", row + 1, r.marks.len()));
        }
        r.marks.push(Mark { side, step, end: None });
        self.open_mark = Some((row, side));
        Ok(())
    }

    /// Removes mark `index` of row `row` (none if there is no such mark).
    pub fn remove_mark(&mut self, row: usize, index: usize) {
        if let Some(r) = self.rows.get_mut(row)
            && index < r.marks.len()
        {
            r.marks.remove(index);
            self.open_mark = None;
        }
    }

    /// Marks the moment both episodes are on screen (the timers start).
    pub fn mark_shown(&mut self, now: f64) {
        if let Some(p) = &mut self.pair
            && p.shown_at.is_none()
        {
            p.shown_at = Some(now);
        }
    }

    /// Gives `verdict` to row `row` at UI time `now`: its time is the time since the pair was shown
    /// or since the previous verdict, whichever is later.
    pub fn set_verdict(&mut self, row: usize, verdict: Verdict, now: f64) {
        let since = self.pair.as_ref().map_or(now, |p| match (p.shown_at, p.last_decision_at) {
            (Some(s), Some(l)) => s.max(l),
            (Some(s), None) => s,
            (None, Some(l)) => l,
            (None, None) => now,
        });
        if let Some(r) = self.rows.get_mut(row) {
            r.verdict = Some(verdict);
            r.seconds = (now - since).max(0.0) as f32;
        }
        if let Some(p) = &mut self.pair {
            p.last_decision_at = Some(now);
        }
    }

    /// Takes row `row`'s verdict back (a verdict given to the wrong row).
    pub fn clear_verdict(&mut self, row: usize) {
        if let Some(r) = self.rows.get_mut(row) {
            r.verdict = None;
            r.seconds = 0.0;
        }
    }

    /// The record a submission writes: the rows with text and a verdict. Rows with a verdict but
    /// no text are an error; rows with text but no verdict (pre-filled, not used) are left out.
    pub fn record(&self, annotator: &str) -> Result<PairRecord, String> {
        let Some(p) = &self.pair else { return Err("no pair on screen".into()) };
        if let Some(i) = self.rows.iter().position(|r| r.verdict.is_some() && r.text.trim().is_empty()) {
            return Err(format!("row {} has a verdict but no axis: type what you judged", i + 1));
        }
        let labels: Vec<AxisLabel> = self
            .rows
            .iter()
            .filter_map(|r| {
                r.verdict.map(|v| AxisLabel {
                    axis: r.text.trim().to_owned(),
                    verdict: v,
                    seconds: r.seconds,
                    marks: r.marks.clone(),
                })
            })
            .collect();
        if labels.is_empty() {
            return Err("give at least one verdict (1 = A, 2 = Equal, 3 = B) before submitting".into());
        }
        Ok(PairRecord {
            id: String::new(),
            annotator: annotator.to_owned(),
            a: p.a.clone(),
            b: p.b.clone(),
            started_unix_ms: p.started_unix_ms,
            ended_unix_ms: now_unix_ms(),
            labels,
            submission: p.submission.clone(),
            content: Vec::new(),
        })
    }

    /// Counts a submission and remembers the pair so it is not shown again.
    pub fn count_submitted(&mut self, record: &PairRecord) {
        self.pairs_done += 1;
        self.labels_done += record.labels.len();
        self.seen.insert(sampler_key(&record.a, &record.b));
    }

    /// Takes an undone submission back: the pair returns with its verdicts.
    pub fn restore(&mut self, record: &PairRecord) {
        self.pairs_done = self.pairs_done.saturating_sub(1);
        self.labels_done = self.labels_done.saturating_sub(record.labels.len());
        self.seen.remove(&sampler_key(&record.a, &record.b));
        let rows = record
            .labels
            .iter()
            .map(|l| AxisRow {
                text: l.axis.clone(),
                verdict: Some(l.verdict),
                seconds: l.seconds,
                marks: l.marks.clone(),
            })
            .collect();
        self.start_pair(record.a.clone(), record.b.clone(), rows);
        if let Some(p) = &mut self.pair {
            p.started_unix_ms = record.started_unix_ms;
            if !record.submission.is_empty() {
                p.submission.clone_from(&record.submission);
            }
        }
    }

    /// Skips the current pair for the rest of the session.
    pub fn skip(&mut self) {
        if let Some(p) = &self.pair {
            self.seen.insert(sampler_key(&p.a, &p.b));
        }
    }

    /// The next pair: never one in `done` (the annotator's stored pairs) or seen this session.
    pub fn next_pair(
        &mut self,
        pool: &[String],
        done: &HashSet<(String, String)>,
        mode: QueueMode,
        scores: Option<&BTreeMap<String, Vec<f32>>>,
    ) -> Option<(String, String)> {
        let mut exclude = done.clone();
        exclude.extend(self.seen.iter().cloned());
        match (mode, scores) {
            (QueueMode::MostUncertain, Some(scores)) => {
                self.seed = self.seed.wrapping_add(1);
                let mut s = UncertaintySampler::new(self.seed, 64, |a: &str, b: &str| uncertainty(scores, a, b));
                s.next_pair(pool, &exclude)
            }
            _ => self.uniform.next_pair(pool, &exclude),
        }
    }
}

/// How unsure the model is about a pair: sum over axes of 4 p (1 - p) with p = sigmoid(z_a - z_b)
/// of the standardised returns (1 per axis when the scores are equal, 0 when far apart).
pub fn uncertainty(scores: &BTreeMap<String, Vec<f32>>, a: &str, b: &str) -> f32 {
    let (Some(za), Some(zb)) = (scores.get(a), scores.get(b)) else { return 0.0 };
    za.iter()
        .zip(zb)
        .map(|(x, y)| {
            let p = 1.0 / (1.0 + (-(x - y)).exp());
            4.0 * p * (1.0 - p)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use std::collections::{BTreeMap, HashSet};

    use fpl_core::data::Verdict;

    use super::{AxisRow, QueueMode, Session, uncertainty};

    fn row(text: &str) -> AxisRow {
        AxisRow { text: text.into(), ..AxisRow::default() }
    }

    #[test]
    fn marks_travel_with_the_label_a_second_mark_makes_a_span_and_undo_brings_them_back() {
        use fpl_core::data::{Mark, Side};
        let mut s = Session::new(1);
        s.start_pair("a".into(), "b".into(), vec![row("bread placed"), row("speed")]);
        s.mark(0, Side::A, 120).unwrap();
        // A second mark on the same row and side ends a span, in step order.
        s.mark(0, Side::A, 100).unwrap();
        // The next one starts anew; a mark on B.
        s.mark(0, Side::B, 40).unwrap();
        s.set_verdict(0, Verdict::A, 0.0);
        s.set_verdict(1, Verdict::B, 0.0);
        let r = s.record("me").unwrap();
        assert_eq!(
            r.labels[0].marks,
            [Mark { side: Side::A, step: 100, end: Some(120) }, Mark { side: Side::B, step: 40, end: None }]
        );
        assert!(r.labels[1].marks.is_empty(), "marks stay on their row");
        // The next pair keeps the axes, not the marks.
        assert!(s.prefill().iter().all(|r| r.marks.is_empty()));
        // An undone submission comes back with its marks; one can be removed.
        s.restore(&r);
        assert_eq!(s.rows[0].marks.len(), 2);
        s.remove_mark(0, 0);
        assert_eq!(s.rows[0].marks, [Mark { side: Side::B, step: 40, end: None }]);
        // A mark at the same step closes the open one without a span; a row stops at the limit.
        s.mark(1, Side::A, 7).unwrap();
        s.mark(1, Side::A, 7).unwrap();
        assert_eq!(s.rows[1].marks, [Mark { side: Side::A, step: 7, end: None }]);
        for k in 1..Mark::MAX_PER_LABEL {
            s.mark(1, if k % 2 == 0 { Side::A } else { Side::B }, k).unwrap();
        }
        assert!(s.mark(1, Side::A, 99).unwrap_err().contains("marks already"));
        assert_eq!(s.rows[1].marks.len(), Mark::MAX_PER_LABEL);
    }

    #[test]
    fn timers_count_from_the_pair_shown_then_from_the_previous_verdict() {
        let mut s = Session::new(1);
        s.start_pair("a".into(), "b".into(), vec![row("speed"), row("right peg")]);
        s.mark_shown(10.0);
        s.set_verdict(0, Verdict::B, 12.5);
        s.set_verdict(1, Verdict::A, 13.0);
        let r = s.record("me").unwrap();
        assert_eq!(r.labels.len(), 2);
        assert!((r.labels[0].seconds - 2.5).abs() < 1e-6);
        assert!((r.labels[1].seconds - 0.5).abs() < 1e-6);
        assert_eq!(r.labels[0].verdict, Verdict::B);
    }

    #[test]
    fn prefilled_rows_without_verdict_are_left_out_and_empty_axes_refused() {
        let mut s = Session::new(1);
        s.start_pair("a".into(), "b".into(), vec![row("speed"), row("gentle")]);
        assert!(s.record("me").is_err(), "no verdict at all");
        s.set_verdict(1, Verdict::Equal, 0.0);
        let r = s.record("me").unwrap();
        assert_eq!(r.labels.len(), 1);
        assert_eq!(r.labels[0].axis, "gentle");
        // The trailing empty row got a verdict: refused with a reason.
        let last = s.rows.len() - 1;
        s.set_verdict(last, Verdict::A, 0.0);
        assert!(s.record("me").unwrap_err().contains("no axis"));
        // The next pair gets the axes back without verdicts.
        let pre = s.prefill();
        assert_eq!(pre.iter().map(|r| r.text.as_str()).collect::<Vec<_>>(), ["speed", "gentle"]);
        assert!(pre.iter().all(|r| r.verdict.is_none()));
    }

    #[test]
    fn the_queue_never_repeats_a_pair() {
        let pool: Vec<String> = (0..4).map(|i| format!("e{i}")).collect();
        let mut done = HashSet::new();
        done.insert(fpl_core::oracle::sampler_key("e0", "e1"));
        let mut s = Session::new(3);
        let mut got = HashSet::new();
        while let Some((a, b)) = s.next_pair(&pool, &done, QueueMode::Random, None) {
            s.start_pair(a.clone(), b.clone(), Vec::new());
            s.skip();
            assert!(got.insert(fpl_core::oracle::sampler_key(&a, &b)), "{a} {b} twice");
        }
        // 6 pairs of 4 episodes, one already done.
        assert_eq!(got.len(), 5);
        assert!(!got.contains(&fpl_core::oracle::sampler_key("e0", "e1")));
    }

    #[test]
    fn uncertainty_is_highest_for_equal_scores() {
        let mut scores = BTreeMap::new();
        scores.insert("a".to_owned(), vec![0.0, 1.0]);
        scores.insert("b".to_owned(), vec![0.0, 1.0]);
        scores.insert("c".to_owned(), vec![5.0, -4.0]);
        assert!((uncertainty(&scores, "a", "b") - 2.0).abs() < 1e-6);
        assert!(uncertainty(&scores, "a", "c") < 0.1);
        let pool: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let mut s = Session::new(0);
        let (x, y) = s.next_pair(&pool, &HashSet::new(), QueueMode::MostUncertain, Some(&scores)).unwrap();
        assert_eq!(fpl_core::oracle::sampler_key(&x, &y), ("a".to_owned(), "b".to_owned()));
    }
}
