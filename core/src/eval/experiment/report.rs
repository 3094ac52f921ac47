//! The experiment's reports: one CSV row per (task, evaluation, method, seed, metric), the units
//! as JSON, and the paper's tables (mean +/- standard error over seeds) in Markdown.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use super::UnitResult;
use crate::Result;
use crate::data::TaskKind;
use crate::methods::Method;

/// One number of one unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub task: TaskKind,
    pub eval: String,
    pub method: Method,
    pub seed: usize,
    pub metric: String,
    pub value: f64,
}

/// Every metric of every unit as rows (T1S only where a rollout succeeded).
pub fn rows(results: &[UnitResult]) -> Vec<Row> {
    let mut out = Vec::new();
    for r in results {
        for e in &r.evals {
            let m = &e.metrics;
            let mut push = |metric: &str, value: f64| {
                out.push(Row {
                    task: r.task,
                    eval: e.name.clone(),
                    method: r.method,
                    seed: r.seed,
                    metric: metric.to_owned(),
                    value,
                });
            };
            push("success", m.success);
            push("throughput", m.throughput);
            if let Some(t) = m.t1s {
                push("t1s", t);
            }
            if r.task == TaskKind::BimodalSquare {
                let n = m.episodes.max(1) as f64;
                push("peg_left", m.peg_left as f64 / n);
                push("peg_right", m.peg_right as f64 / n);
            } else {
                push("partial", m.partial);
                push("full", m.full);
                push("strict", m.strict);
            }
            for (axis, v) in &e.axis_means {
                push(&format!("axis:{axis}"), *v);
            }
        }
    }
    out
}

/// Pearson correlation of `x` and `y` (0 when either is constant).
pub fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().max(1) as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let cov: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    cov / (vx * vy).sqrt().max(1e-12)
}

/// Mean and standard error (sample standard deviation / sqrt(n); 0 for one seed).
pub fn mean_se(v: &[f64]) -> Option<(f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return Some((mean, 0.0));
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some((mean, (var / n).sqrt()))
}

type Key = (TaskKind, String, Method, String);

fn grouped(rows: &[Row]) -> BTreeMap<Key, Vec<f64>> {
    let mut g: BTreeMap<Key, Vec<f64>> = BTreeMap::new();
    for r in rows {
        g.entry((r.task, r.eval.clone(), r.method, r.metric.clone())).or_default().push(r.value);
    }
    g
}

fn cell(
    g: &BTreeMap<Key, Vec<f64>>,
    task: TaskKind,
    eval: &str,
    method: Method,
    metric: &str,
    digits: usize,
) -> String {
    g.get(&(task, eval.to_owned(), method, metric.to_owned()))
        .and_then(|v| mean_se(v))
        .map_or_else(|| "–".to_owned(), |(m, se)| format!("{m:.digits$} ± {se:.digits$}"))
}

/// The paper's tables for the methods present in `results`.
pub fn table_markdown(results: &[UnitResult]) -> String {
    let g = grouped(&rows(results));
    let present = |m: &Method| results.iter().any(|r| r.method == *m);
    let methods: Vec<Method> = Method::TABLE.into_iter().filter(present).collect();
    let seeds = |task: TaskKind, m: Method| results.iter().filter(|r| r.task == task && r.method == m).count();
    let (sq, re) = (TaskKind::BimodalSquare, TaskKind::ObjectRearrangement);
    let mut s = String::from("Mean ± standard error over seeds (n = seeds per cell).\n\n");
    s += "| Method | Object rearrangement (success) | Bimodal square (throughput) | Bimodal square inverted (throughput) |\n";
    s += "|---|---|---|---|\n";
    for m in &methods {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            m.label(),
            cell(&g, re, "normal", *m, "success", 2),
            cell(&g, sq, "normal", *m, "throughput", 2),
            cell(&g, sq, "inverted", *m, "throughput", 2)
        );
    }
    s += &margins_markdown(results);
    for (eval, title) in [("normal", "Bimodal Square, standard direction"), ("inverted", "Bimodal Square, inverted")] {
        if !results.iter().any(|r| r.task == sq) {
            break;
        }
        let _ = write!(
            s,
            "\n{title}\n\n| Method | n | Success | T1S | Throughput | left peg | right peg |\n|---|---|---|---|---|---|---|\n"
        );
        for m in &methods {
            let n = *m;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} |",
                m.label(),
                seeds(sq, *m),
                cell(&g, sq, eval, n, "success", 2),
                cell(&g, sq, eval, n, "t1s", 1),
                cell(&g, sq, eval, n, "throughput", 2),
                cell(&g, sq, eval, n, "peg_left", 2),
                cell(&g, sq, eval, n, "peg_right", 2)
            );
        }
    }
    if results.iter().any(|r| r.task == re) {
        let axes: Vec<&str> = crate::oracle::task_axes(re).iter().map(|a| a.name).collect();
        let _ = write!(
            s,
            "\nObject Rearrangement (success is strict: both placed, bread first, none dropped)\n\n| Method | n | Partial | Full | Strict |"
        );
        for a in &axes {
            let _ = write!(s, " {a} |");
        }
        s += "\n|---|---|---|---|---|";
        s += &"---|".repeat(axes.len());
        s += "\n";
        for m in &methods {
            let n = *m;
            let _ = write!(
                s,
                "| {} | {} | {} | {} | {} |",
                m.label(),
                seeds(re, *m),
                cell(&g, re, "normal", n, "partial", 2),
                cell(&g, re, "normal", n, "full", 2),
                cell(&g, re, "normal", n, "strict", 2)
            );
            for a in &axes {
                let _ = write!(s, " {} |", cell(&g, re, "normal", n, &format!("axis:{a}"), 2));
            }
            s += "\n";
        }
        s += "\nThe axis columns are the mean ground-truth value over rollouts, higher is better on each: order +1 \
              bread first, -1 can first; placed 1 or 0; dropped +1 placed gently, -1 placed by a drop, 0 not placed.\n";
    }
    s
}

/// One headline column's per-seed values of `method` (seed order).
fn per_seed(rows: &[Row], task: TaskKind, eval: &str, metric: &str, method: Method) -> Vec<(usize, f64)> {
    let mut v: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.task == task && r.eval == eval && r.metric == metric && r.method == method)
        .map(|r| (r.seed, r.value))
        .collect();
    v.sort_by_key(|(s, _)| *s);
    v
}

/// FPL's margin over the best other method on each headline column: the mean of the per-seed
/// differences (the methods share each seed's data) with its standard error, and whether it
/// exceeds two standard errors. Empty without FPL and another method.
pub fn margins_markdown(results: &[UnitResult]) -> String {
    let columns = [
        (TaskKind::ObjectRearrangement, "normal", "success", "Object rearrangement success"),
        (TaskKind::BimodalSquare, "normal", "throughput", "Bimodal square throughput"),
        (TaskKind::BimodalSquare, "inverted", "throughput", "Bimodal square inverted throughput"),
    ];
    let fpl = Method::Fpl;
    let rows = rows(results);
    let mut found: Vec<(&str, &str, f64, f64, usize)> = Vec::new();
    for (task, eval, metric, title) in columns {
        let ours = per_seed(&rows, task, eval, metric, fpl);
        if ours.is_empty() {
            continue;
        }
        let mean_of = |v: &[(usize, f64)]| v.iter().map(|(_, x)| x).sum::<f64>() / v.len().max(1) as f64;
        let best = Method::TABLE
            .into_iter()
            .filter(|m| *m != Method::Fpl)
            .map(|m| (m, per_seed(&rows, task, eval, metric, m)))
            .filter(|(_, v)| !v.is_empty())
            .max_by(|a, b| mean_of(&a.1).total_cmp(&mean_of(&b.1)));
        let Some((m, theirs)) = best else { continue };
        let diffs: Vec<f64> =
            ours.iter().filter_map(|(seed, a)| theirs.iter().find(|(t, _)| t == seed).map(|(_, b)| a - b)).collect();
        if let Some((d, se)) = mean_se(&diffs) {
            found.push((title, m.label(), d, se, diffs.len()));
        }
    }
    if found.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\nFPL's margin over the best other method, per column: the mean of the per-seed differences ± its standard \
         error (n = seeds both have).\n\n| Column | Best other | Margin | n | Beyond 2 s.e. |\n|---|---|---|---|---|\n",
    );
    let verdict = |d: f64, se: f64, n: usize| match (n, d > 2.0 * se) {
        (0 | 1, _) => ("–", "cannot be judged from one seed"),
        (_, true) => ("yes", "exceeds two standard errors"),
        (_, false) => ("no", "does not exceed two standard errors"),
    };
    for &(title, best, d, se, n) in &found {
        let _ = writeln!(s, "| {title} | {best} | {d:+.2} ± {se:.2} | {n} | {} |", verdict(d, se, n).0);
    }
    for &(title, best, d, se, n) in &found {
        let _ = write!(s, "\n{title}: FPL's lead over {best} is {d:+.2} ± {se:.2}, which {}.\n", verdict(d, se, n).1);
    }
    s
}

/// Writes results.csv, results.json and table.md into `out`.
pub fn write_reports(out: &Path, results: &[UnitResult]) -> Result<()> {
    // Metric names carry axis names (typed by people): neutralised as any text cell.
    let t = |v: &dyn std::fmt::Display| crate::data::text_cell(&v.to_string());
    let csv = crate::data::csv_document(
        &["task", "eval", "method", "seed", "metric", "value"],
        rows(results)
            .into_iter()
            .map(|r| vec![t(&r.task), t(&r.eval), t(&r.method), r.seed.to_string(), t(&r.metric), r.value.to_string()]),
    )?;
    crate::data::write_atomic(&out.join("results.csv"), csv.as_bytes())?;
    crate::data::write_json(&out.join("results.json"), results)?;
    let text = table_markdown(results) + "\n" + &phase_markdown(results);
    crate::data::write_atomic(&out.join("table.md"), text.as_bytes())
}

/// Seconds per phase, per task and method, summed over seeds. A stage shared by several methods
/// (demos, labels, the reward model, the BC rollouts) is counted in the unit that built it. These
/// are one job's seconds: with `--jobs 2` the groups ran two at a time, so the wall time is about
/// half the total (`wall_time.jsonl` holds each invocation's wall time).
pub fn phase_markdown(results: &[UnitResult]) -> String {
    let mut phases: Vec<String> = Vec::new();
    for r in results {
        for (p, _) in &r.phases {
            if !phases.contains(p) {
                phases.push(p.clone());
            }
        }
    }
    let mut s = String::from("Time by phase (seconds on one job, summed over seeds)\n");
    for task in [TaskKind::BimodalSquare, TaskKind::ObjectRearrangement] {
        if !results.iter().any(|r| r.task == task) {
            continue;
        }
        let _ = write!(s, "\n{task}\n\n| Method |");
        for p in &phases {
            let _ = write!(s, " {p} |");
        }
        s += " total |\n|---|";
        s += &"---|".repeat(phases.len() + 1);
        s += "\n";
        let mut column = vec![0.0; phases.len()];
        for m in Method::TABLE {
            let units: Vec<&UnitResult> = results.iter().filter(|r| r.task == task && r.method == m).collect();
            if units.is_empty() {
                continue;
            }
            let _ = write!(s, "| {} |", m.label());
            let mut total = 0.0;
            for (i, p) in phases.iter().enumerate() {
                // Folded from +0.0: an empty f64 sum is -0.0, printed "-0".
                let v: f64 = units.iter().flat_map(|u| &u.phases).filter(|(q, _)| q == p).fold(0.0, |a, (_, t)| a + t);
                column[i] += v;
                total += v;
                let _ = write!(s, " {v:.0} |");
            }
            let _ = writeln!(s, " {total:.0} |");
        }
        s += "| all |";
        for v in &column {
            let _ = write!(s, " {v:.0} |");
        }
        let _ = writeln!(s, " {:.0} |", column.iter().sum::<f64>());
    }
    s
}
