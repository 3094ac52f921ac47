//! Who labelled what, and how far annotators agree: per annotator their pairs, labels per axis,
//! labels with marks and seconds per label; per axis, on the episode pairs two or more people judged along it, the
//! share of agreeing verdicts and Cohen's kappa (chance-corrected agreement over A / B / Equal,
//! per pair of annotators, averaged).

use std::collections::BTreeMap;

use super::{PairRecord, Verdict};

/// One annotator's work.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnnotatorSummary {
    pub name: String,
    pub pairs: usize,
    pub labels: usize,
    /// Labels that carry marks (where it happened).
    pub marked: usize,
    /// Mean seconds per label (0 without labels).
    pub seconds_per_label: f64,
    /// Labels per axis.
    pub per_axis: BTreeMap<String, usize>,
}

/// Agreement along one axis between annotators who judged the same episode pair.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisAgreement {
    pub axis: String,
    /// Comparisons of two annotators' verdicts on one pair (k annotators on a pair give k(k-1)/2).
    pub comparisons: usize,
    /// Share of those comparisons with the same verdict.
    pub agreeing: f64,
    /// Cohen's kappa of each pair of annotators on the pairs both judged, averaged weighted by
    /// their comparisons (none when no pair of annotators has a defined kappa).
    pub kappa: Option<f64>,
}

/// Per annotator, sorted by name; `axis_of` names the axis a typed text belongs to.
pub fn annotators(pairs: &[PairRecord], axis_of: &dyn Fn(&str) -> String) -> Vec<AnnotatorSummary> {
    let mut by: BTreeMap<&str, (AnnotatorSummary, f64)> = BTreeMap::new();
    for p in pairs {
        let (s, secs) = by.entry(p.annotator.as_str()).or_default();
        s.pairs += 1;
        for l in &p.labels {
            s.labels += 1;
            s.marked += usize::from(!l.marks.is_empty());
            *secs += f64::from(l.seconds);
            *s.per_axis.entry(axis_of(&l.axis)).or_default() += 1;
        }
    }
    by.into_iter()
        .map(|(name, (mut s, secs))| {
            name.clone_into(&mut s.name);
            s.seconds_per_label = if s.labels > 0 { secs / s.labels as f64 } else { 0.0 };
            s
        })
        .collect()
}

/// Two annotators (by name) -> their verdicts on the pairs both judged.
type ByRaters = BTreeMap<(String, String), Vec<(Verdict, Verdict)>>;

/// Per axis with at least one comparison, sorted by axis.
pub fn agreement(pairs: &[PairRecord], axis_of: &dyn Fn(&str) -> String) -> Vec<AxisAgreement> {
    // (axis, unordered pair) -> (annotator, verdict for the pair in sorted order), one per person.
    let mut judged: BTreeMap<(String, (String, String)), BTreeMap<String, Verdict>> = BTreeMap::new();
    for p in pairs {
        let swapped = p.a > p.b;
        let key = if swapped { (p.b.clone(), p.a.clone()) } else { (p.a.clone(), p.b.clone()) };
        for l in &p.labels {
            let v = if swapped { l.verdict.flipped() } else { l.verdict };
            judged.entry((axis_of(&l.axis), key.clone())).or_default().insert(p.annotator.clone(), v);
        }
    }
    // Per axis and pair of annotators (by name), their verdicts on the pairs both judged.
    let mut per_axis: BTreeMap<String, ByRaters> = BTreeMap::new();
    for ((axis, _), who) in judged {
        let v: Vec<(String, Verdict)> = who.into_iter().collect();
        for i in 0..v.len() {
            for j in i + 1..v.len() {
                let raters = (v[i].0.clone(), v[j].0.clone());
                per_axis.entry(axis.clone()).or_default().entry(raters).or_default().push((v[i].1, v[j].1));
            }
        }
    }
    per_axis
        .into_iter()
        .map(|(axis, by_raters)| {
            let comparisons: usize = by_raters.values().map(Vec::len).sum();
            let agree = by_raters.values().flatten().filter(|(x, y)| x == y).count();
            // Cohen's kappa of each pair of annotators, weighted by their comparisons.
            let kappas: Vec<(f64, usize)> = by_raters.values().filter_map(|c| cohen(c).map(|k| (k, c.len()))).collect();
            let weight: usize = kappas.iter().map(|(_, n)| n).sum();
            let kappa = (weight > 0).then(|| kappas.iter().map(|(k, n)| k * *n as f64).sum::<f64>() / weight as f64);
            AxisAgreement { axis, comparisons, agreeing: agree as f64 / comparisons as f64, kappa }
        })
        .collect()
}

/// Cohen's kappa of two raters' verdicts on the same items (none when chance agreement is 1).
fn cohen(c: &[(Verdict, Verdict)]) -> Option<f64> {
    let n = c.len() as f64;
    let agreeing = c.iter().filter(|(x, y)| x == y).count() as f64 / n;
    let share =
        |first: bool, v: Verdict| c.iter().filter(|(x, y)| if first { *x == v } else { *y == v }).count() as f64 / n;
    let chance: f64 = [Verdict::A, Verdict::B, Verdict::Equal].iter().map(|&v| share(true, v) * share(false, v)).sum();
    (chance < 1.0 - 1e-12).then(|| (agreeing - chance) / (1.0 - chance))
}

#[cfg(test)]
mod tests {
    use super::{agreement, annotators};
    use crate::data::{AxisLabel, PairRecord, Verdict};

    fn pair(who: &str, a: &str, b: &str, labels: &[(&str, Verdict, f32)]) -> PairRecord {
        PairRecord {
            id: String::new(),
            annotator: who.into(),
            a: a.into(),
            b: b.into(),
            started_unix_ms: 0,
            ended_unix_ms: 0,
            labels: labels
                .iter()
                .map(|(axis, verdict, seconds)| AxisLabel {
                    axis: (*axis).into(),
                    verdict: *verdict,
                    seconds: *seconds,
                    marks: Vec::new(),
                })
                .collect(),
            submission: String::new(),
            content: Vec::new(),
        }
    }

    fn same(t: &str) -> String {
        if t == "quick" { "speed".into() } else { t.into() }
    }

    #[test]
    fn counts_per_annotator_and_axis() {
        let p = [
            pair("ann", "e0", "e1", &[("speed", Verdict::A, 2.0), ("gentle", Verdict::B, 4.0)]),
            pair("bob", "e2", "e3", &[("quick", Verdict::A, 3.0)]),
            pair("ann", "e4", "e5", &[("speed", Verdict::Equal, 6.0)]),
        ];
        let s = annotators(&p, &same);
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].name.as_str(), s[0].pairs, s[0].labels), ("ann", 2, 3));
        assert!((s[0].seconds_per_label - 4.0).abs() < 1e-9);
        assert_eq!(s[0].per_axis["speed"], 2);
        assert_eq!(s[1].per_axis["speed"], 1, "'quick' counts as speed");
    }

    /// Four pairs judged by two people along "speed" (one shown to them in the other order), by
    /// hand: they agree on 3 of 4; ann says A, A, B, B and bob A, A, B, A (both in sorted order),
    /// chance = 0.5 * 0.75 + 0.5 * 0.25 = 0.5, kappa = (0.75 - 0.5) / 0.5 = 0.5.
    #[test]
    fn agreement_and_kappa_by_hand() {
        let p = [
            pair("ann", "e0", "e1", &[("speed", Verdict::A, 1.0)]),
            pair("bob", "e1", "e0", &[("quick", Verdict::B, 1.0)]), // = A in sorted order
            pair("ann", "e2", "e3", &[("speed", Verdict::A, 1.0)]),
            pair("bob", "e2", "e3", &[("speed", Verdict::A, 1.0)]),
            pair("ann", "e4", "e5", &[("speed", Verdict::B, 1.0)]),
            pair("bob", "e4", "e5", &[("speed", Verdict::B, 1.0)]),
            pair("ann", "e6", "e7", &[("speed", Verdict::B, 1.0), ("gentle", Verdict::A, 1.0)]),
            pair("bob", "e6", "e7", &[("speed", Verdict::A, 1.0)]),
            pair("cat", "e8", "e9", &[("speed", Verdict::A, 1.0)]), // nobody else: no comparison
        ];
        let a = agreement(&p, &same);
        assert_eq!(a.len(), 1, "gentle was judged by one person only: {a:?}");
        assert_eq!((a[0].axis.as_str(), a[0].comparisons), ("speed", 4));
        assert!((a[0].agreeing - 0.75).abs() < 1e-9);
        assert!((a[0].kappa.unwrap() - 0.5).abs() < 1e-9, "{:?}", a[0].kappa);
    }

    /// Three annotators: each pair of them gets its own kappa, weighted by its comparisons.
    #[test]
    fn kappa_is_per_pair_of_annotators() {
        let mut p = vec![
            pair("ann", "e0", "e1", &[("speed", Verdict::A, 1.0)]),
            pair("bob", "e0", "e1", &[("speed", Verdict::A, 1.0)]),
            pair("ann", "e2", "e3", &[("speed", Verdict::A, 1.0)]),
            pair("bob", "e2", "e3", &[("speed", Verdict::A, 1.0)]),
            pair("ann", "e4", "e5", &[("speed", Verdict::B, 1.0)]),
            pair("bob", "e4", "e5", &[("speed", Verdict::B, 1.0)]),
            pair("ann", "e6", "e7", &[("speed", Verdict::B, 1.0)]),
            pair("bob", "e6", "e7", &[("speed", Verdict::A, 1.0)]),
        ];
        // ann and cat agree on both of theirs: kappa 1; ann and bob 0.5 (as above).
        p.push(pair("ann", "e8", "e9", &[("speed", Verdict::A, 1.0)]));
        p.push(pair("cat", "e8", "e9", &[("speed", Verdict::A, 1.0)]));
        p.push(pair("ann", "e10", "e11", &[("speed", Verdict::B, 1.0)]));
        p.push(pair("cat", "e10", "e11", &[("speed", Verdict::B, 1.0)]));
        let a = agreement(&p, &same);
        assert_eq!(a[0].comparisons, 6);
        assert!((a[0].kappa.unwrap() - (0.5 * 4.0 + 1.0 * 2.0) / 6.0).abs() < 1e-9, "{:?}", a[0].kappa);
    }
}
