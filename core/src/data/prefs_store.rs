//! The preference store: append-only JSONL, one line per submitted pair or retraction.
//!
//! Every append takes an exclusive lock on the file, first reads what other writers appended since
//! (so ids stay unique and the in-memory view stays whole), writes the line with one `write`, and
//! fsyncs before returning. On open, a torn last line (a crash mid-write) is reported with its byte
//! offset and skipped; before the next append it is moved to `<store>.torn` and cut off, so it is
//! never merged with a new record and never silently lost. A last line that is a whole record
//! missing only its newline is not torn: it loads, and the next append writes its newline first.
//! Bad lines are reported with their line number; every good line still loads. Entry ids are
//! above every id the file holds, in lines that load or not ([`next_id_number`]).

use std::collections::HashSet;
use std::io::{Read as _, Seek as _, SeekFrom, Write as _};
use std::path::{Path, PathBuf};

use super::prefs::{PREFS_SCHEMA, PairRecord, StoreEntry, StoreLine, now_unix_ms, submitted};
use crate::{Error, Result};

/// A line of the store that did not load.
#[derive(Clone, Debug, PartialEq)]
pub struct LineProblem {
    /// 1-based line number.
    pub line: usize,
    /// Byte offset of the line's start.
    pub offset: u64,
    pub message: String,
    /// The line is the unterminated tail of the file (a crash mid-write).
    pub torn: bool,
}

impl std::fmt::Display for LineProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.torn {
            write!(f, "line {} (byte {}): torn last line skipped: {}", self.line, self.offset, self.message)
        } else {
            write!(f, "line {} (byte {}): {}", self.line, self.offset, self.message)
        }
    }
}

/// Parses store bytes into (1-based line, entry) pairs and problems. `first_line` and
/// `base_offset` say where `bytes` start in the file.
pub fn parse_store(bytes: &[u8], first_line: usize, base_offset: u64) -> (Vec<(usize, StoreEntry)>, Vec<LineProblem>) {
    let mut entries = Vec::new();
    let mut problems = Vec::new();
    let mut start = 0usize;
    let mut line_no = first_line;
    while start < bytes.len() {
        let (end, terminated) = match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(i) => (start + i, true),
            None => (bytes.len(), false),
        };
        let raw = &bytes[start..end];
        let offset = base_offset + start as u64;
        if !raw.iter().all(u8::is_ascii_whitespace) {
            match parse_line(raw) {
                Ok(entry) => entries.push((line_no, entry)),
                Err(message) => problems.push(LineProblem { line: line_no, offset, message, torn: !terminated }),
            }
        }
        start = end + 1;
        line_no += 1;
    }
    (entries, problems)
}

fn parse_line(raw: &[u8]) -> std::result::Result<StoreEntry, String> {
    let value: serde_json::Value = serde_json::from_slice(raw).map_err(|e| format!("not JSON: {e}"))?;
    let schema = value.get("schema").and_then(serde_json::Value::as_u64).ok_or("no schema version")?;
    if schema > u64::from(PREFS_SCHEMA) {
        return Err(format!("schema version {schema} is newer than this fpl understands ({PREFS_SCHEMA})"));
    }
    let line: StoreLine = serde_json::from_value(value).map_err(|e| format!("bad record: {e}"))?;
    if let StoreEntry::Pair(p) = &line.entry {
        validate_pair(p)?;
    }
    Ok(line.entry)
}

/// The number of an entry id ("p-000012" -> 12), if it has one.
pub fn id_number(id: &str) -> Option<usize> {
    id.rsplit_once('-').and_then(|(_, n)| n.parse().ok())
}

/// The number of the first id written in `raw` (`"id": "p-000012"`), for a line that does not
/// load: its id stays taken.
fn id_number_in(raw: &[u8]) -> Option<usize> {
    let text = String::from_utf8_lossy(raw);
    let rest = &text[text.find("\"id\"")? + 4..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start().strip_prefix('"')?;
    id_number(&rest[..rest.find('"')?])
}

/// The number for the next entry id: above every id in `entries`, above `taken` (ids of lines
/// that did not load) and above the line count `lines`, so an id is never given twice whatever
/// the file holds.
/// `None` when the largest id is `usize::MAX`: no id is left above it.
pub fn next_id_number(entries: &[StoreEntry], taken: usize, lines: usize) -> Option<usize> {
    entries.iter().filter_map(|e| id_number(e.id())).max().unwrap_or(0).max(taken).max(lines).checked_add(1)
}

/// The pairs of `entries` that no later retraction takes back, in store order.
pub fn active_pairs(entries: &[StoreEntry]) -> Vec<&PairRecord> {
    let retracted: HashSet<&str> = entries
        .iter()
        .filter_map(|e| match e {
            StoreEntry::Retract { retracts, .. } => Some(retracts.as_str()),
            StoreEntry::Pair(_) => None,
        })
        .collect();
    entries
        .iter()
        .filter_map(|e| match e {
            StoreEntry::Pair(p) if !retracted.contains(p.id.as_str()) => Some(p),
            StoreEntry::Pair(_) | StoreEntry::Retract { .. } => None,
        })
        .collect()
}

/// `entry` as one line of a store file (with the schema version, no newline): what
/// [`parse_store`] and `fpl prefs import` read.
pub fn store_line(entry: &StoreEntry) -> Result<String> {
    serde_json::to_string(&StoreLine { schema: PREFS_SCHEMA, entry: entry.clone() })
        .map_err(|e| Error::encode(format!("store entry {}", entry.id()), e))
}

/// Checks what a pair must satisfy before it is stored.
pub fn validate_pair(p: &PairRecord) -> std::result::Result<(), String> {
    if p.a.trim().is_empty() || p.b.trim().is_empty() {
        return Err("a pair must name two episodes".into());
    }
    if p.labels.is_empty() {
        return Err(format!("pair {} has no axis labels", p.id));
    }
    for l in &p.labels {
        if l.axis.trim().is_empty() {
            return Err(format!("pair {}: an axis text is empty", p.id));
        }
        if !l.seconds.is_finite() || l.seconds < 0.0 {
            return Err(format!("pair {}: axis '{}' has a bad time {}", p.id, l.axis, l.seconds));
        }
    }
    Ok(())
}

/// An open preference store.
#[derive(Debug)]
pub struct PreferenceStore {
    path: PathBuf,
    entries: Vec<StoreEntry>,
    /// Line number of each entry.
    entry_lines: Vec<usize>,
    problems: Vec<LineProblem>,
    /// Bytes of the file already reflected in `entries` (always at a line boundary).
    known_len: u64,
    lines: usize,
    /// The largest id number in a line that did not load.
    taken: usize,
    /// The file ends in a complete record without its newline (written before the newline made
    /// it to disk): the next append writes that newline first.
    missing_newline: bool,
}

impl PreferenceStore {
    /// Opens (or starts, if absent) the store at `path`. Problems are collected, not fatal.
    pub fn open(path: &Path) -> Result<Self> {
        let mut store = Self {
            path: path.to_path_buf(),
            entries: Vec::new(),
            entry_lines: Vec::new(),
            problems: Vec::new(),
            known_len: 0,
            lines: 0,
            taken: 0,
            missing_newline: false,
        };
        if path.exists() {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            store.ingest(&bytes, 0);
        }
        Ok(store)
    }

    fn ingest(&mut self, bytes: &[u8], base: u64) {
        // Whole lines are taken, and an unterminated tail that is a complete record (only its
        // newline is missing); any other tail stays outside `known_len`.
        let mut whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let (entries, problems) = parse_store(bytes, self.lines + 1, base);
        #[allow(clippy::naive_bytecount, reason = "stores are small; not worth a dependency")]
        let newlines = bytes[..whole].iter().filter(|&&b| b == b'\n').count();
        self.lines += newlines;
        let tail = &bytes[whole..];
        if !tail.iter().all(u8::is_ascii_whitespace) && parse_line(tail).is_ok() {
            whole = bytes.len();
            self.lines += 1;
            self.missing_newline = true;
        }
        for (line, entry) in entries {
            self.entry_lines.push(line);
            self.entries.push(entry);
        }
        for p in &problems {
            let start = usize::try_from(p.offset - base).unwrap_or(bytes.len()).min(bytes.len());
            let end = bytes[start..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |i| start + i);
            self.taken = self.taken.max(id_number_in(&bytes[start..end]).unwrap_or(0));
        }
        self.problems.extend(problems);
        self.known_len = base + whole as u64;
    }

    /// The store file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every entry that loaded, in file order.
    pub fn entries(&self) -> &[StoreEntry] {
        &self.entries
    }

    /// Lines that did not load (with line numbers and byte offsets).
    pub fn problems(&self) -> &[LineProblem] {
        &self.problems
    }

    /// Pairs that count: submitted and not retracted.
    pub fn active_pairs(&self) -> Vec<&PairRecord> {
        active_pairs(&self.entries)
    }

    /// Pairs whose episodes are not all in `episode_ids`, as messages naming file, line and pair.
    pub fn unknown_episodes(&self, episode_ids: &HashSet<&str>) -> Vec<String> {
        let active: HashSet<&str> = self.active_pairs().iter().map(|p| p.id.as_str()).collect();
        self.entries
            .iter()
            .zip(&self.entry_lines)
            .filter_map(|(e, line)| match e {
                StoreEntry::Pair(p) if active.contains(p.id.as_str()) => Some((p, line)),
                _ => None,
            })
            .filter(|(p, _)| !episode_ids.contains(p.a.as_str()) || !episode_ids.contains(p.b.as_str()))
            .map(|(p, line)| {
                format!(
                    "{}: line {line}: pair {} names an episode that is not in the project ({} / {})",
                    self.path.display(),
                    p.id,
                    p.a,
                    p.b
                )
            })
            .collect()
    }

    /// Appends a pair (its id is assigned here) and returns it once it is on disk. A pair whose
    /// submission id an active pair of the store already has is not stored again: that pair is
    /// returned (a retry of a submission whose answer was lost).
    pub fn append_pair(&mut self, mut pair: PairRecord) -> Result<PairRecord> {
        validate_pair(&pair).map_err(|m| Error::Invalid(format!("{}: {m}", self.path.display())))?;
        let submission = pair.submission.clone();
        let stored = self.append_or_find(
            |entries| submitted(entries, &submission).map(|p| StoreEntry::Pair(p.clone())),
            |n| {
                pair.id = format!("p-{n:06}");
                StoreEntry::Pair(pair.clone())
            },
        )?;
        match stored {
            StoreEntry::Pair(p) => Ok(p),
            StoreEntry::Retract { .. } => Err(Error::Internal("appended the wrong entry kind")),
        }
    }

    /// Appends a retraction of `pair_id` (undo).
    pub fn retract(&mut self, pair_id: &str, annotator: &str) -> Result<()> {
        if !self.active_pairs().iter().any(|p| p.id == pair_id) {
            return Err(Error::Invalid(format!("{}: no active pair '{pair_id}' to undo", self.path.display())));
        }
        self.append_with(|n| StoreEntry::Retract {
            id: format!("r-{n:06}"),
            retracts: pair_id.to_owned(),
            annotator: annotator.to_owned(),
            at_unix_ms: now_unix_ms(),
        })?;
        Ok(())
    }

    /// Retracts the newest active pair of `annotator`; returns its id.
    pub fn retract_last(&mut self, annotator: &str) -> Result<Option<String>> {
        let Some(id) = self.active_pairs().iter().rev().find(|p| p.annotator == annotator).map(|p| p.id.clone()) else {
            return Ok(None);
        };
        self.retract(&id, annotator)?;
        Ok(Some(id))
    }

    /// Locks the file, catches up with other writers, repairs a torn tail, writes one line, fsyncs.
    fn append_with(&mut self, make: impl FnOnce(usize) -> StoreEntry) -> Result<StoreEntry> {
        self.append_or_find(|_| None, make)
    }

    /// [`Self::append_with`], unless `find` (asked once the store has caught up, under the lock)
    /// returns an entry already stored: then that, and nothing is written.
    fn append_or_find(
        &mut self,
        find: impl FnOnce(&[StoreEntry]) -> Option<StoreEntry>,
        make: impl FnOnce(usize) -> StoreEntry,
    ) -> Result<StoreEntry> {
        let path = self.path.clone();
        let io = |e| Error::io(&path, e);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let created = !path.exists();
        let mut file = std::fs::OpenOptions::new().read(true).append(true).create(true).open(&path).map_err(io)?;
        file.lock().map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len < self.known_len {
            // Someone repaired or replaced the file: start over from its current content.
            *self = Self::open(&path)?;
        }
        if len > self.known_len {
            let mut tail = Vec::new();
            file.seek(SeekFrom::Start(self.known_len)).map_err(io)?;
            file.read_to_end(&mut tail).map_err(io)?;
            let base = self.known_len;
            // Problems of lines other writers appended are reported like those found at open.
            self.ingest(&tail, base);
            if self.known_len < len {
                self.cut_torn_tail(&mut file, len)?;
            }
        }
        if let Some(found) = find(&self.entries) {
            // It may be a line whose fsync failed (the caller retries): sync before saying stored.
            super::fsutil::sync_data(&file).map_err(io)?;
            file.unlock().map_err(io)?;
            return Ok(found);
        }
        let Some(n) = next_id_number(&self.entries, self.taken, self.lines) else {
            file.unlock().map_err(io)?;
            return Err(Error::bad_file(&path, "an id number is the largest there is: no new id is left above it"));
        };
        let entry = make(n);
        let record = serde_json::to_vec(&StoreLine { schema: PREFS_SCHEMA, entry: entry.clone() })
            .map_err(|e| Error::encode(path.display(), e))?;
        // The last record's missing newline first, then this one.
        let mut line = if self.missing_newline { vec![b'\n'] } else { Vec::new() };
        line.extend_from_slice(&record);
        line.push(b'\n');
        file.write_all(&line).map_err(io)?;
        super::fsutil::sync_data(&file).map_err(io)?;
        if created {
            // A new file's name lives in its folder: synced, or a crash can lose the whole store.
            super::fsutil::sync_dir(path.parent().unwrap_or_else(|| Path::new("")))?;
        }
        self.known_len += line.len() as u64;
        self.missing_newline = false;
        self.lines += 1;
        self.entry_lines.push(self.lines);
        self.entries.push(entry.clone());
        file.unlock().map_err(io)?;
        Ok(entry)
    }

    /// Moves the unterminated tail `known_len..len` to `<store>.torn` and truncates it away.
    fn cut_torn_tail(&mut self, file: &mut std::fs::File, len: u64) -> Result<()> {
        let io = |e| Error::io(&self.path, e);
        let mut fragment = Vec::new();
        file.seek(SeekFrom::Start(self.known_len)).map_err(io)?;
        file.read_to_end(&mut fragment).map_err(io)?;
        let torn_path = self.path.with_extension("jsonl.torn");
        let torn_created = !torn_path.exists();
        let mut torn = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(&torn_path)
            .map_err(|e| Error::io(&torn_path, e))?;
        let header = format!(
            "# torn tail of {} at byte {} ({} bytes), cut before an append\n",
            self.path.display(),
            self.known_len,
            len - self.known_len
        );
        torn.write_all(header.as_bytes())
            .and_then(|()| torn.write_all(&fragment))
            .and_then(|()| torn.write_all(b"\n"))
            .map_err(|e| Error::io(&torn_path, e))?;
        torn.sync_data().map_err(|e| Error::io(&torn_path, e))?;
        if torn_created {
            super::fsutil::sync_dir(torn_path.parent().unwrap_or_else(|| Path::new("")))?;
        }
        file.set_len(self.known_len).map_err(io)?;
        file.sync_data().map_err(io)?;
        tracing::warn!(
            "{}: moved a torn last line (byte {}) to {}",
            self.path.display(),
            self.known_len,
            torn_path.display()
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;
    use crate::data::{AxisLabel, Verdict};

    fn speed_pair() -> PairRecord {
        PairRecord {
            id: String::new(),
            annotator: "ann".into(),
            a: "demo-00000".into(),
            b: "demo-00001".into(),
            started_unix_ms: 1,
            ended_unix_ms: 2,
            labels: vec![AxisLabel { axis: "speed".into(), verdict: Verdict::B, seconds: 1.0, marks: Vec::new() }],
            submission: crate::data::new_submission_id(),
            content: Vec::new(),
        }
    }

    /// A store holding the largest id there is: an append is refused with the file named (the
    /// next id wrapped to p-000000 in release builds, and every later one after it).
    #[test]
    fn no_id_is_given_above_the_largest_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prefs.jsonl");
        let mut store = PreferenceStore::open(&path).unwrap();
        let mut top = store.append_pair(speed_pair()).unwrap();
        top.id = format!("p-{}", usize::MAX);
        std::fs::write(&path, store_line(&StoreEntry::Pair(top)).unwrap()).unwrap();
        let mut store = PreferenceStore::open(&path).unwrap();
        let err = store.append_pair(speed_pair()).unwrap_err().to_string();
        assert!(err.contains("prefs.jsonl") && err.contains("no new id"), "{err}");
        assert_eq!(PreferenceStore::open(&path).unwrap().entries().len(), 1, "nothing was written");
    }

    /// The folder is synced when the store file is made (its name lives there), not on every append.
    #[test]
    fn the_folder_is_synced_when_the_store_is_created() {
        let dir = tempfile::tempdir().unwrap();
        let mut store = PreferenceStore::open(&dir.path().join("prefs.jsonl")).unwrap();
        let syncs = || super::super::fsutil::DIR_SYNCS.with(std::cell::Cell::get);
        let before = syncs();
        store.append_pair(speed_pair()).unwrap();
        assert_eq!(syncs(), before + 1);
        store.append_pair(speed_pair()).unwrap();
        assert_eq!(syncs(), before + 1);
    }

    /// The write reached the file but its fsync failed: the caller saw an error and sends the
    /// same submission again. Exactly one judgement is stored, and a new one gets a new id.
    #[test]
    fn a_failed_fsync_then_a_retry_stores_the_judgement_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prefs.jsonl");
        let mut store = PreferenceStore::open(&path).unwrap();
        let pair = speed_pair();
        super::super::fsutil::FAILING_SYNCS.with(|n| n.set(2));
        let err = store.append_pair(pair.clone()).unwrap_err().to_string();
        assert!(err.contains("injected fsync failure") && err.contains("prefs.jsonl"), "{err}");
        // The retry finds the written line: it is synced before it counts as stored, and a
        // failed sync then is an error again, not an acknowledgement.
        let again = store.append_pair(pair.clone()).unwrap_err().to_string();
        assert!(again.contains("injected fsync failure"), "{again}");
        let stored = store.append_pair(pair.clone()).unwrap();
        let reopened = PreferenceStore::open(&path).unwrap();
        assert_eq!(reopened.entries().len(), 1, "one judgement on disk: {:?}", reopened.entries());
        assert_eq!(reopened.active_pairs()[0].id, stored.id);
        let next = store.append_pair(PairRecord { submission: crate::data::new_submission_id(), ..pair }).unwrap();
        assert_ne!(next.id, stored.id);
    }
}
