//! A small mutation fuzzer on stable Rust for the readers of user files: mutates valid inputs
//! (bytes, or the values of a JSON document), runs a target on each under `catch_unwind`, and
//! fails on the first panic or on an input slower than [`SLOW`]. Deterministic: a case is
//! replayed from its number. Inputs that failed are written under `target/fuzz-failures/` to
//! be added to the regression corpus (`tests/fuzz-corpus/<target>/`), which every run replays
//! first.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fpl_core::rng::Rng;
use serde_json::Value;

/// An input taking longer than this is a hang: a case still running after it ends the test
/// process (a hang never returns, so a check after the case would never run).
pub const SLOW: Duration = Duration::from_secs(2);

/// The watchdog: one thread per process looking at every running case; one still running after
/// [`SLOW`] has its input written under target/fuzz-failures/ and ends the process with a message.
mod watchdog {
    use std::path::{Path, PathBuf};
    use std::sync::{Arc, Mutex, OnceLock};
    use std::time::{Duration, Instant};

    #[derive(Default)]
    struct Running {
        name: String,
        failures: PathBuf,
        case: usize,
        since: Option<Instant>,
        limit: Duration,
        label: String,
        input: Vec<u8>,
    }

    type Slots = Mutex<Vec<Arc<Mutex<Running>>>>;

    fn slots() -> &'static Slots {
        static SLOTS: OnceLock<Slots> = OnceLock::new();
        SLOTS.get_or_init(|| {
            let _ = std::thread::Builder::new().name("fuzz-watchdog".into()).spawn(|| {
                loop {
                    std::thread::sleep(Duration::from_millis(100));
                    let all: Vec<Arc<Mutex<Running>>> = slots().lock().map(|s| s.clone()).unwrap_or_default();
                    for slot in all {
                        let Ok(r) = slot.lock() else { continue };
                        if r.since.is_some_and(|t| t.elapsed() > r.limit) {
                            let _ = std::fs::create_dir_all(&r.failures);
                            let file = r.failures.join(format!("{}.case-{}", r.label, r.case));
                            let _ = std::fs::write(&file, &r.input);
                            eprintln!(
                                "fuzz {}: case {} still running after {:?} (a hang); its input is in {}",
                                r.name,
                                r.case,
                                r.limit,
                                file.display()
                            );
                            std::process::exit(101);
                        }
                    }
                }
            });
            Mutex::new(Vec::new())
        })
    }

    /// The watch of one fuzz run.
    pub struct Watch(Arc<Mutex<Running>>);

    pub fn watch(name: &str, failures: &Path, limit: Duration) -> Watch {
        let slot = Arc::new(Mutex::new(Running {
            name: name.to_owned(),
            failures: failures.to_path_buf(),
            limit,
            ..Running::default()
        }));
        if let Ok(mut s) = slots().lock() {
            s.push(Arc::clone(&slot));
        }
        Watch(slot)
    }

    impl Watch {
        pub fn start(&self, case: usize) {
            if let Ok(mut r) = self.0.lock() {
                r.case = case;
                r.since = Some(Instant::now());
                r.label.clear();
                r.input.clear();
            }
        }

        pub fn input(&self, label: &str, input: &[u8]) {
            if let Ok(mut r) = self.0.lock() {
                label.clone_into(&mut r.label);
                input.clone_into(&mut r.input);
            }
        }

        pub fn stop(&self) {
            if let Ok(mut r) = self.0.lock() {
                r.since = None;
            }
        }
    }

    impl Drop for Watch {
        fn drop(&mut self) {
            if let Ok(mut s) = slots().lock() {
                s.retain(|x| !Arc::ptr_eq(x, &self.0));
            }
        }
    }
}

/// Cases per target: `FPL_FUZZ_CASES` (scripts/fuzz.sh sets 100 000), else `default`.
pub fn cases(default: usize) -> usize {
    std::env::var("FPL_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Values that break readers: sizes near the limits, signs, non-numbers, empty and hostile text.
fn awkward(rng: &mut Rng) -> Value {
    let pick = [
        serde_json::json!(0),
        serde_json::json!(-1),
        serde_json::json!(1),
        serde_json::json!(3),
        serde_json::json!(1e12),
        serde_json::json!(u64::MAX),
        serde_json::json!(i64::MIN),
        serde_json::json!(1e308),
        serde_json::json!(-0.0),
        serde_json::json!(0.5),
        Value::Null,
        serde_json::json!(true),
        serde_json::json!(""),
        serde_json::json!("../../outside"),
        serde_json::json!("/etc/passwd"),
        serde_json::json!("a\u{0}b"),
        serde_json::json!("NaN"),
        serde_json::json!([]),
        serde_json::json!({}),
        serde_json::json!([1e30, -1e30]),
    ];
    pick[rng.below(pick.len())].clone()
}

/// Every node of `v` as a path of object keys / array indices.
fn paths(v: &Value, at: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    out.push(at.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                at.push(PathStep::Key(k.clone()));
                paths(c, at, out);
                at.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                at.push(PathStep::Index(i));
                paths(c, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

#[derive(Clone, Debug)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn node<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (PathStep::Key(k), Value::Object(m)) => m.get_mut(k)?,
            (PathStep::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// The mutations of one case.
pub struct Mutator {
    rng: Rng,
}

impl Mutator {
    /// The mutator of case `case` of target `target`: the same pair gives the same inputs.
    pub fn new(target: &str, case: u64) -> Self {
        let h = fpl_core::data::fnv1a_hex([target]);
        let seed = u64::from_str_radix(&h[..h.len().min(16)], 16).unwrap_or(0);
        Self { rng: Rng::derive(seed, case) }
    }

    /// A number below `n`.
    pub fn below(&mut self, n: usize) -> usize {
        self.rng.below(n)
    }

    /// `seed` with one to four byte-level changes: a flipped bit, a byte set to a syntax
    /// character, a range deleted or duplicated, random bytes inserted, a truncation.
    pub fn bytes(&mut self, seed: &[u8]) -> Vec<u8> {
        let mut b = seed.to_vec();
        for _ in 0..=self.rng.below(4) {
            let n = b.len();
            match self.rng.below(7) {
                0 if n > 0 => {
                    let i = self.rng.below(n);
                    b[i] ^= 1 << self.rng.below(8);
                }
                1 if n > 0 => {
                    const SYNTAX: &[u8] = b"{}[]\",:0-9e.\n\\ \x00\xff";
                    let i = self.rng.below(n);
                    b[i] = SYNTAX[self.rng.below(SYNTAX.len())];
                }
                2 if n > 0 => {
                    let i = self.rng.below(n);
                    let len = 1 + self.rng.below((n - i).min(64));
                    b.drain(i..i + len);
                }
                3 if n > 0 => {
                    let i = self.rng.below(n);
                    let len = 1 + self.rng.below((n - i).min(64));
                    let copy: Vec<u8> = b[i..i + len].to_vec();
                    let at = self.rng.below(n + 1);
                    b.splice(at..at, copy);
                }
                4 => {
                    let at = self.rng.below(n + 1);
                    let extra: Vec<u8> = (0..=self.rng.below(16)).map(|_| self.rng.below(256) as u8).collect();
                    b.splice(at..at, extra);
                }
                5 if n > 0 => b.truncate(self.rng.below(n)),
                _ if n > 0 => {
                    // A little-endian u64 written over 8 bytes: the length fields of binary headers.
                    let i = self.rng.below(n);
                    let v: u64 = [0, 1, u64::MAX, u64::MAX / 2, 1 << 40, n as u64][self.rng.below(6)];
                    for (k, byte) in v.to_le_bytes().iter().enumerate() {
                        if let Some(slot) = b.get_mut(i + k) {
                            *slot = *byte;
                        }
                    }
                }
                _ => {}
            }
        }
        b
    }

    /// `seed` with one to three of its values replaced by awkward ones, or a key removed, or an
    /// array shortened or lengthened.
    pub fn json(&mut self, seed: &Value) -> Value {
        let mut v = seed.clone();
        for _ in 0..=self.rng.below(3) {
            let mut all = Vec::new();
            paths(&v, &mut Vec::new(), &mut all);
            let path = all[self.rng.below(all.len())].clone();
            let choice = self.rng.below(5);
            let fresh = awkward(&mut self.rng);
            let Some(n) = node(&mut v, &path) else { continue };
            match (choice, n) {
                (0, Value::Object(m)) if !m.is_empty() => {
                    let k = m.keys().nth(self.rng.below(m.len())).cloned().unwrap_or_default();
                    m.remove(&k);
                }
                (1, Value::Array(a)) if !a.is_empty() => {
                    let keep = self.rng.below(a.len());
                    a.truncate(keep);
                }
                (2, Value::Array(a)) if !a.is_empty() => {
                    let copy = a[self.rng.below(a.len())].clone();
                    a.push(copy);
                }
                (_, n) => *n = fresh,
            }
        }
        v
    }

    /// A mutated JSON text: mostly structured mutations of `seed`, sometimes byte ones.
    pub fn json_text(&mut self, seed: &Value) -> Vec<u8> {
        let text = serde_json::to_vec(seed).unwrap_or_default();
        if self.rng.chance(0.25) { self.bytes(&text) } else { serde_json::to_vec(&self.json(seed)).unwrap_or(text) }
    }
}

/// The JSON header of a safetensors file `bytes`, with the metadata string under `key` unpacked
/// into JSON (so that its values can be mutated), and where the data starts.
fn header_of(bytes: &[u8], key: &str) -> (Value, usize) {
    let n = bytes.get(..8).map_or(0, |b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize);
    let mut h: Value = serde_json::from_slice(bytes.get(8..8 + n).unwrap_or_default()).unwrap_or_default();
    let inner = h["__metadata__"][key].as_str().and_then(|t| serde_json::from_str::<Value>(t).ok());
    if let Some(inner) = inner {
        h["__metadata__"][key] = inner;
    }
    (h, 8 + n)
}

/// The safetensors file of `header` (its `key` metadata packed back into a string) over `data`.
fn file_of(header: &Value, key: &str, data: &[u8]) -> Vec<u8> {
    let mut h = header.clone();
    if let Some(m) = h.get_mut("__metadata__").and_then(|m| m.get_mut(key))
        && !m.is_string()
    {
        *m = Value::String(m.to_string());
    }
    let text = serde_json::to_vec(&h).unwrap_or_default();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(data);
    out
}

/// A valid safetensors file whose metadata string under `key` is JSON: the seed of a target that
/// mutates either its bytes or the values of that metadata.
pub struct SafetensorsSeed {
    pub bytes: Vec<u8>,
    key: String,
    header: Value,
    data_at: usize,
}

impl SafetensorsSeed {
    pub fn new(bytes: Vec<u8>, key: &str) -> Self {
        let (header, data_at) = header_of(&bytes, key);
        Self { bytes, key: key.to_owned(), header, data_at }
    }

    /// One case: a third byte mutations of the file, the rest mutations of the header's values.
    pub fn mutate(&self, m: &mut Mutator) -> Vec<u8> {
        if m.below(3) == 0 {
            m.bytes(&self.bytes)
        } else {
            file_of(&m.json(&self.header), &self.key, &self.bytes[self.data_at..])
        }
    }
}

/// How a file of a folder target is mutated.
enum Seed {
    /// By its values, sometimes its bytes.
    Json(Value),
    /// A safetensors file (weights): its bytes, or the values of its header.
    Tensors(SafetensorsSeed),
    /// Any other file: its bytes.
    Bytes,
}

/// Fuzzes the files of a folder (JSON files by their values, weight files by their header and
/// bytes, others by bytes): each case mutates one of `files` (read once as seeds),
/// runs `check` (true: accepted), and restores the file. Corpus inputs are labelled with the file
/// name they replace.
pub fn run_on_files(name: &str, n: usize, files: &[PathBuf], check: &mut dyn FnMut() -> bool) -> Report {
    run_on_files_within(name, n, SLOW, files, check)
}

/// [`run_on_files`] where a case may take up to `limit` (a target whose refusal of a hanging
/// input is itself a timeout).
pub fn run_on_files_within(
    name: &str,
    n: usize,
    limit: Duration,
    files: &[PathBuf],
    check: &mut dyn FnMut() -> bool,
) -> Report {
    let seeds: Vec<(Vec<u8>, Seed)> = files
        .iter()
        .map(|f| {
            let b = std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            let seed = if f.extension().is_some_and(|e| e == "safetensors") {
                Seed::Tensors(SafetensorsSeed::new(b.clone(), ""))
            } else if let Ok(v) = serde_json::from_slice(&b) {
                Seed::Json(v)
            } else {
                Seed::Bytes
            };
            (b, seed)
        })
        .collect();
    let labels = file_labels(files);
    let label = |k: usize| labels[k].clone();
    let write =
        |k: usize, b: &[u8]| std::fs::write(&files[k], b).unwrap_or_else(|e| panic!("{}: {e}", files[k].display()));
    let check = std::cell::RefCell::new(check);
    run_within(
        name,
        n,
        limit,
        &mut |corpus_label, b| {
            let k = (0..files.len())
                .find(|&k| label(k) == corpus_label)
                .unwrap_or_else(|| panic!("{name}: corpus input '{corpus_label}' names none of {labels:?}"));
            write(k, b);
            let ok = (check.borrow_mut())();
            write(k, &seeds[k].0);
            ok
        },
        &mut |m, keep| {
            let k = m.below(files.len());
            let input = match &seeds[k].1 {
                Seed::Json(v) => m.json_text(v),
                Seed::Tensors(t) => t.mutate(m),
                Seed::Bytes => m.bytes(&seeds[k].0),
            };
            write(k, &input);
            keep(&label(k), input);
            let ok = (check.borrow_mut())();
            write(k, &seeds[k].0);
            ok
        },
    )
}

/// The corpus label of each of `files`: its name, or where two share a name, its path below
/// the files' common folder with `+` for `/` (`meta+episodes+chunk-000+file-000.parquet`).
fn file_labels(files: &[PathBuf]) -> Vec<String> {
    let name = |f: &PathBuf| f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut common: Vec<_> = files.first().map(|f| f.components().collect()).unwrap_or_default();
    for f in files {
        let c: Vec<_> = f.components().collect();
        let same = common.iter().zip(&c).take_while(|(a, b)| a == b).count();
        common.truncate(same.min(c.len().saturating_sub(1)));
    }
    files
        .iter()
        .map(|f| {
            if files.iter().filter(|g| name(g) == name(f)).count() == 1 {
                return name(f);
            }
            let below: Vec<String> =
                f.components().skip(common.len()).map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
            below.join("+")
        })
        .collect()
}

/// What a target calls with the input it is about to read: (label, bytes).
pub type Keep<'a> = dyn FnMut(&str, Vec<u8>) + 'a;

/// The result of a fuzz run.
#[derive(Debug, Default)]
pub struct Report {
    pub target: String,
    pub cases: usize,
    /// Cases the target refused with an error (the rest were accepted).
    pub refused: usize,
    pub corpus: usize,
    pub slowest: Duration,
}

fn repo_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs `target` on the regression corpus of `name` (each file replayed through `replay` with
/// its label, the file name up to ".case") and on `n` generated cases. `target` gets the case's
/// mutator and a `keep(label, input)` to call with what it is about to read (the label says
/// which file it stands for), and returns true when the input was accepted, false when it was
/// refused with an error. Panics (the test fails) on a panic inside the target or a case slower
/// than [`SLOW`], after writing the kept input as target/fuzz-failures/NAME/LABEL.case-N: copy
/// it into the corpus once fixed.
pub fn run(
    name: &str,
    n: usize,
    replay: &mut dyn FnMut(&str, &[u8]) -> bool,
    target: &mut dyn FnMut(&mut Mutator, &mut Keep<'_>) -> bool,
) -> Report {
    run_within(name, n, SLOW, replay, target)
}

/// [`run`] where a case may take up to `limit`.
pub fn run_within(
    name: &str,
    n: usize,
    limit: Duration,
    replay: &mut dyn FnMut(&str, &[u8]) -> bool,
    target: &mut dyn FnMut(&mut Mutator, &mut Keep<'_>) -> bool,
) -> Report {
    let mut report = Report { target: name.to_owned(), ..Default::default() };
    let corpus = repo_dir().join("tests").join("fuzz-corpus").join(name);
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&corpus).into_iter().flatten().flatten().map(|e| e.path()).filter(|p| p.is_file()).collect();
    files.sort();
    for f in files {
        let bytes = std::fs::read(&f).unwrap_or_default();
        let file_name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let label = file_name.split(".case").next().unwrap_or_default().to_owned();
        let t = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| replay(&label, &bytes)));
        assert!(outcome.is_ok(), "{name}: corpus input {} panics", f.display());
        assert!(t.elapsed() < limit, "{name}: corpus input {} took {:?}", f.display(), t.elapsed());
        report.corpus += 1;
    }
    let failures = repo_dir().join("target").join("fuzz-failures").join(name);
    let watch = watchdog::watch(name, &failures, limit);
    for case in 0..n {
        let mut m = Mutator::new(name, case as u64);
        let mut last: (String, Vec<u8>) = (String::new(), Vec::new());
        let t = Instant::now();
        watch.start(case);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            target(&mut m, &mut |label, input| {
                watch.input(label, &input);
                last = (label.to_owned(), input);
            })
        }));
        watch.stop();
        let took = t.elapsed();
        let failed = match &outcome {
            Err(_) => Some("panicked".to_owned()),
            Ok(_) if took >= limit => Some(format!("took {took:?}")),
            Ok(_) => None,
        };
        if let Some(why) = failed {
            let _ = std::fs::create_dir_all(&failures);
            let file = failures.join(format!("{}.case-{case}", last.0));
            let _ = std::fs::write(&file, &last.1);
            panic!("{name}: case {case} {why}; its input is in {}", file.display());
        }
        report.refused += usize::from(outcome.is_ok_and(|accepted| !accepted));
        report.slowest = report.slowest.max(took);
        report.cases += 1;
    }
    eprintln!(
        "fuzz {name}: {} cases ({} refused with an error), {} corpus inputs, 0 panics, slowest {:?}",
        report.cases, report.refused, report.corpus, report.slowest
    );
    report
}

/// The case number the hang probe is at (counted per call of its target).
#[cfg(test)]
fn watchdog_probe_case() -> usize {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    /// Run by [`a_case_that_hangs_ends_the_run_while_it_runs`] in a child process: a target whose
    /// third case never returns.
    #[test]
    #[ignore = "the child of a_case_that_hangs_ends_the_run_while_it_runs"]
    fn hanging_child() {
        super::run("hang-probe", 5, &mut |_, _| true, &mut |_, keep| {
            keep("input", vec![1, 2, 3]);
            if super::watchdog_probe_case() == 2 {
                std::thread::sleep(std::time::Duration::from_mins(10));
            }
            true
        });
    }

    /// A case that hangs fails the run while it hangs (the check after a case never came).
    #[test]
    fn a_case_that_hangs_ends_the_run_while_it_runs() {
        let start = std::time::Instant::now();
        let out = std::process::Command::new(std::env::current_exe().unwrap_or_default())
            .args(["--ignored", "--exact", "fuzz::tests::hanging_child", "--nocapture"])
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(101), "{err}");
        assert!(err.contains("hang-probe: case 2 still running"), "{err}");
        assert!(start.elapsed() < std::time::Duration::from_mins(1), "{:?}", start.elapsed());
    }
}

#[cfg(test)]
mod label_tests {
    use std::path::PathBuf;

    #[test]
    fn files_of_one_name_get_their_path_as_label() {
        let files: Vec<PathBuf> =
            ["/d/meta/info.json", "/d/meta/episodes/chunk-000/file-000.parquet", "/d/data/chunk-000/file-000.parquet"]
                .iter()
                .map(PathBuf::from)
                .collect();
        assert_eq!(
            super::file_labels(&files),
            ["info.json", "meta+episodes+chunk-000+file-000.parquet", "data+chunk-000+file-000.parquet"]
        );
    }
}
