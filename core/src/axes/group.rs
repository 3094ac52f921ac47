//! Grouping suggestions: which typed phrasings name the same policy axis.
//!
//! Embedding similarity alone is not enough: MiniLM puts "left peg" and "right peg" at 0.98 and
//! "speed" and "slowness" at 0.69. Two phrasings may share a group only if (1) their cosine
//! similarity is at least the threshold against every member already in the group (complete
//! linkage, so groups cannot chain), and (2) a lexical guard finds no conflict: they do not name
//! different objects, different directions or sides, different events, or opposite poles of a
//! quality (fast vs slow), and they agree on negation. The guard's word classes are listed below;
//! a word outside every class never blocks.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

/// Default similarity threshold for suggesting that two phrasings mean the same axis.
pub const DEFAULT_THRESHOLD: f32 = 0.38;

/// Terms that identify *which thing* an axis is about, by class; each term lists its word forms.
/// Two phrasings that both name a term of one class, but no common term, name two axes.
const CLASSES: &[&[&[&str]]] = &[
    // objects of the tasks and common household objects
    &[
        &["bread"],
        &["can"],
        &["nut"],
        &["cup", "cups"],
        &["plate", "plates"],
        &["bowl", "bowls"],
        &["cube"],
        &["toast"],
        &["shorts"],
        &["cutlery"],
        &["spatula"],
        &["milk"],
        &["cereal"],
    ],
    // sides and directions
    &[
        &["left"],
        &["right"],
        &["front"],
        &["back"],
        &["top"],
        &["bottom"],
        &["up"],
        &["down"],
        &["inside"],
        &["outside"],
    ],
    // events
    &[
        &["placed", "place", "placing", "placement"],
        &["dropped", "drop", "dropping", "drops"],
        &["grasped", "grasp", "grasping", "grip"],
        &["released", "release", "releasing"],
        &["spilled", "spill", "spilling"],
        &["order", "ordering", "sequence"],
    ],
    // colours
    &[&["red"], &["blue"], &["green"], &["yellow"], &["orange"], &["black"], &["white"]],
];

/// Opposite poles of a quality: a phrasing with a word from one pole never joins the other pole.
const POLES: &[(&[&str], &[&str])] = &[
    (
        &["fast", "faster", "quick", "quickly", "quickness", "speed", "speedy", "rapid", "rapidly", "hurry"],
        &["slow", "slower", "slowly", "slowness", "sluggish"],
    ),
    (
        &[
            "careful",
            "carefully",
            "carefulness",
            "gentle",
            "gently",
            "soft",
            "softly",
            "smooth",
            "smoothly",
            "smoothness",
        ],
        &["careless", "carelessly", "rough", "roughly", "jerky", "abrupt", "violent"],
    ),
    (
        &["correct", "right", "good", "better", "success", "successful"],
        &["wrong", "incorrect", "bad", "worse", "failure", "failed"],
    ),
    (&["more", "high", "higher", "most"], &["less", "low", "lower", "least", "fewer"]),
];

const NEGATIONS: &[&str] = &["not", "no", "never", "without", "didn't", "didnt", "don't", "dont", "isn't", "wasn't"];

/// Lower-case words of a phrasing (letters, digits and apostrophes).
pub fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !(c.is_alphanumeric() || c == '\''))
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

/// Why two phrasings must not be merged, if they must not.
pub fn guard_conflict(a: &str, b: &str) -> Option<String> {
    let (wa, wb) = (words(a), words(b));
    let has = |ws: &[String], w: &str| ws.iter().any(|x| x == w);
    // "right" is both a side and a quality word; as a side it conflicts only with sides.
    for class in CLASSES {
        let terms = |ws: &[String]| -> Vec<&str> {
            class.iter().filter(|forms| forms.iter().any(|f| has(ws, f))).map(|forms| forms[0]).collect()
        };
        let (ta, tb) = (terms(&wa), terms(&wb));
        if !ta.is_empty() && !tb.is_empty() && !ta.iter().any(|t| tb.contains(t)) {
            return Some(format!("'{a}' names {} where '{b}' names {}", ta.join("/"), tb.join("/")));
        }
    }
    for (pos, neg) in POLES {
        let a_pos = pos.iter().any(|w| has(&wa, w));
        let a_neg = neg.iter().any(|w| has(&wa, w));
        let b_pos = pos.iter().any(|w| has(&wb, w));
        let b_neg = neg.iter().any(|w| has(&wb, w));
        if (a_pos && b_neg && !b_pos) || (a_neg && b_pos && !a_pos) {
            return Some(format!("'{a}' and '{b}' name opposite qualities"));
        }
    }
    let neg_a = NEGATIONS.iter().any(|w| has(&wa, w));
    let neg_b = NEGATIONS.iter().any(|w| has(&wb, w));
    if neg_a != neg_b {
        return Some(format!("only one of '{a}' and '{b}' is negated"));
    }
    None
}

/// A suggested group of phrasings, named after its most frequent member.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    pub name: String,
    pub phrasings: Vec<String>,
}

/// Suggests groups for `texts` (phrasing, count), most frequent first, using `embed` vectors.
/// Phrasings without an embedding stay alone.
pub fn suggest_groups<S: std::hash::BuildHasher>(
    texts: &[(String, usize)],
    embed: &HashMap<String, Vec<f32>, S>,
    threshold: f32,
) -> Vec<Group> {
    let mut order: Vec<&(String, usize)> = texts.iter().collect();
    order.sort_by(|x, y| y.1.cmp(&x.1).then_with(|| x.0.len().cmp(&y.0.len())).then_with(|| x.0.cmp(&y.0)));
    let mut groups: Vec<Vec<&str>> = Vec::new();
    for (text, _) in order {
        let Some(e) = embed.get(text) else {
            groups.push(vec![text]);
            continue;
        };
        let mut best: Option<(usize, f32)> = None;
        for (gi, g) in groups.iter().enumerate() {
            let mut worst = f32::INFINITY;
            let mut ok = true;
            for m in g {
                let Some(em) = embed.get(*m) else {
                    ok = false;
                    break;
                };
                if guard_conflict(text, m).is_some() {
                    ok = false;
                    break;
                }
                worst = worst.min(super::cosine(e, em));
            }
            if ok && worst >= threshold && best.is_none_or(|(_, s)| worst > s) {
                best = Some((gi, worst));
            }
        }
        match best {
            Some((gi, _)) => groups[gi].push(text),
            None => groups.push(vec![text]),
        }
    }
    groups
        .into_iter()
        .map(|g| Group { name: g[0].to_owned(), phrasings: g.into_iter().map(str::to_owned).collect() })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::guard_conflict;

    #[test]
    fn guard_blocks_objects_sides_events_poles_and_negation() {
        assert!(guard_conflict("left peg", "right peg").is_some());
        assert!(guard_conflict("nut on the left peg", "nut on the right peg").is_some());
        assert!(guard_conflict("speed", "slowness").is_some());
        assert!(guard_conflict("bread placed", "can placed").is_some());
        assert!(guard_conflict("bread placed", "bread dropped").is_some());
        assert!(guard_conflict("dropped the bread", "did not drop the bread").is_some());
        assert!(guard_conflict("speed", "fast").is_none());
        assert!(guard_conflict("speed", "how quickly it finishes").is_none());
        assert!(guard_conflict("right peg", "nut on the right peg").is_none());
        assert!(guard_conflict("bread drop", "bread dropped").is_none(), "word forms of one event agree");
    }
}
