//! Preference records: a pair of episodes, who judged it, when, and a verdict per typed axis.

use serde::{Deserialize, Serialize};

/// Version written into every store line; lines of a newer version are refused.
pub const PREFS_SCHEMA: u32 = 1;

/// Which episode is better along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Verdict {
    A,
    B,
    Equal,
}

impl Verdict {
    /// Parses "A", "B" or "Equal" (the FPL reference layout's spelling).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "A" => Some(Self::A),
            "B" => Some(Self::B),
            "Equal" => Some(Self::Equal),
            _ => None,
        }
    }

    /// "A", "B" or "Equal".
    pub fn as_str(self) -> &'static str {
        match self {
            Self::A => "A",
            Self::B => "B",
            Self::Equal => "Equal",
        }
    }

    /// The verdict with A and B swapped.
    pub fn flipped(self) -> Self {
        match self {
            Self::A => Self::B,
            Self::B => Self::A,
            Self::Equal => Self::Equal,
        }
    }
}

/// One axis of one pair: the text as typed, the verdict, the seconds it took to decide, and
/// where in the episodes it was decided (optional).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisLabel {
    pub axis: String,
    pub verdict: Verdict,
    pub seconds: f32,
    /// "This is where it happened": steps of episode A or B the annotator put on this axis
    /// (none: the label says nothing about when; records written before marks read as none,
    /// and a label without marks is written as before).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub marks: Vec<Mark>,
}

/// Which episode of a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    A,
    B,
}

/// A step (or a span of steps, `step` to `end`) of one episode of a pair, marked on an axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mark {
    pub side: Side,
    pub step: usize,
    /// The span's last step (none: a single step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<usize>,
}

impl Mark {
    /// Marks one label may carry (the Annotate view stops there, `fpl serve` refuses more).
    pub const MAX_PER_LABEL: usize = 8;

    /// The first and last step marked.
    pub fn span(&self) -> (usize, usize) {
        (self.step, self.end.unwrap_or(self.step).max(self.step))
    }

    /// None if the mark lies within an episode of `len` steps (steps 0..=len) and its span does
    /// not end before it starts; otherwise what is wrong, naming `episode`.
    pub fn problem(&self, episode: &str, len: usize) -> Option<String> {
        let end = self.end.unwrap_or(self.step);
        (self.step > len || end > len || end < self.step).then(|| {
            format!("a mark at steps {}..={end} does not lie within episode '{episode}' (steps 0..={len})", self.step)
        })
    }
}

/// A submitted pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairRecord {
    /// Unique within the store ("p-000017"), assigned when appended.
    pub id: String,
    pub annotator: String,
    /// Episode ids.
    pub a: String,
    pub b: String,
    /// Wall-clock start and end, Unix milliseconds.
    pub started_unix_ms: u64,
    pub ended_unix_ms: u64,
    pub labels: Vec<AxisLabel>,
    /// Made by the client once per pair it shows (empty: none, as in records written before it
    /// existed). A store that already holds an active pair with this submission id stores nothing
    /// and answers with that pair, so a retry after a lost answer never stores a judgement twice.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub submission: String,
    /// The content hashes of episodes `a` and `b` when they were judged
    /// ([`super::EpisodeMeta::content_hash`]; empty: not recorded). A label whose episode has
    /// changed since is stale: reported, and not trained on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub content: Vec<String>,
}

/// The active pair of `entries` made by submission `submission` (none for an empty id).
pub fn submitted<'a>(entries: &'a [StoreEntry], submission: &str) -> Option<&'a PairRecord> {
    if submission.is_empty() {
        return None;
    }
    super::prefs_store::active_pairs(entries).into_iter().find(|p| p.submission == submission)
}

/// A new submission id: unique across processes and calls (time, process, a counter).
pub fn new_submission_id() -> String {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // The browser has no process id (std::process::id panics there); a page is one writer.
    #[cfg(not(target_arch = "wasm32"))]
    let pid = std::process::id();
    #[cfg(target_arch = "wasm32")]
    let pid = 0u32;
    format!("s-{:x}-{pid:x}-{n:x}", now_unix_ms())
}

/// One line of the store.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum StoreEntry {
    /// A submitted pair.
    Pair(PairRecord),
    /// Undo: the pair `retracts` no longer counts.
    Retract { id: String, retracts: String, annotator: String, at_unix_ms: u64 },
}

impl StoreEntry {
    /// The entry's own id.
    pub fn id(&self) -> &str {
        match self {
            Self::Pair(p) => &p.id,
            Self::Retract { id, .. } => id,
        }
    }
}

/// The line as stored: the schema version next to the entry.
#[derive(Serialize, Deserialize)]
pub(crate) struct StoreLine {
    pub schema: u32,
    #[serde(flatten)]
    pub entry: StoreEntry,
}

/// Current wall-clock time in Unix milliseconds (0 if the clock is before 1970).
pub fn now_unix_ms() -> u64 {
    #[cfg(not(target_arch = "wasm32"))]
    {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
    }
    #[cfg(target_arch = "wasm32")]
    {
        // The browser's clock (milliseconds since 1970, a float).
        js_sys::Date::now().max(0.0) as u64
    }
}
