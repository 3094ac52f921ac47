//! The paper's evaluation metrics over a set of rollouts.

use serde::{Deserialize, Serialize};

use crate::data::{EpisodeMeta, Outcome, Peg};

/// Metrics of one evaluation (paper section 5; definitions in DESIGN.md "Evaluation").
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub episodes: usize,
    /// Share of rollouts that reached the task's success.
    pub success: f64,
    /// Mean first-success step over the successful rollouts (None: no success).
    pub t1s: Option<f64>,
    /// Mean over all rollouts of 300 / first-success step (0 for a failure).
    pub throughput: f64,
    /// Final nut position counts (Bimodal Square).
    pub peg_left: usize,
    pub peg_right: usize,
    pub peg_none: usize,
    /// Mean first-success-on-a-peg step per peg (the compositionality figure), any task mode.
    pub t_on_left: Option<f64>,
    pub t_on_right: Option<f64>,
    /// Rearrangement: at least one object placed / both placed / both, in order, none dropped.
    pub partial: f64,
    pub full: f64,
    pub strict: f64,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Computes the metrics of finished rollouts.
pub fn metrics(episodes: &[EpisodeMeta]) -> Metrics {
    let n = episodes.len();
    let nf = n.max(1) as f64;
    let firsts: Vec<f64> = episodes.iter().filter_map(|e| e.first_success_step).map(|s| s as f64).collect();
    let throughput = firsts.iter().map(|s| 300.0 / s.max(1.0)).fold(0.0, |a, b| a + b) / nf;
    let mut m = Metrics {
        episodes: n,
        success: firsts.len() as f64 / nf,
        t1s: mean(&firsts),
        throughput,
        ..Metrics::default()
    };
    let mut on = [Vec::new(), Vec::new()];
    let (mut partial, mut full, mut strict) = (0usize, 0usize, 0usize);
    for e in episodes {
        match e.outcome {
            Outcome::Square { peg } => {
                match peg {
                    Peg::Left => m.peg_left += 1,
                    Peg::Right => m.peg_right += 1,
                    Peg::None => m.peg_none += 1,
                }
                let first_on = e.events.iter().find(|ev| ev.kind == crate::data::EventKind::OnPeg);
                if let Some(ev) = first_on {
                    let i = usize::from(ev.object == Peg::Right.name());
                    on[i].push(ev.step as f64);
                }
            }
            Outcome::Rearrangement(r) => {
                partial += usize::from(r.bread_placed || r.can_placed);
                full += usize::from(r.bread_placed && r.can_placed);
                strict += usize::from(r.strict_success());
            }
            Outcome::Unknown => {}
        }
    }
    m.t_on_left = mean(&on[0]);
    m.t_on_right = mean(&on[1]);
    m.partial = partial as f64 / nf;
    m.full = full as f64 / nf;
    m.strict = strict as f64 / nf;
    m
}
