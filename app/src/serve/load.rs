//! A load and fault run of `fpl serve` (the server as a child process of the binary `fpl`):
//! clients on 127.0.0.1 asking for pairs, fetching some bundles, submitting, and undoing some of
//! their submissions by id; a misbehaving client holding idle connections open; the server
//! killed with SIGKILL during the run and started again on the same port. Afterwards every
//! acknowledged label (not undone) must be in the store exactly once. `fpl bench serve-faults`
//! prints its figures; `app/tests/cli_serve.rs` runs a shorter one.

use std::collections::{HashMap, HashSet};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use super::client;

/// What to run.
pub struct Plan {
    /// The `fpl` binary.
    pub fpl: PathBuf,
    /// A project with annotators `client0`.. (their tokens, in order).
    pub project: PathBuf,
    pub tokens: Vec<String>,
    pub seconds: f64,
    /// Connections the misbehaving client keeps open, sending nothing.
    pub idle: usize,
    /// SIGKILLs of the server, evenly spread over the run.
    pub kills: usize,
}

/// What happened.
#[derive(Debug, Default)]
pub struct Report {
    pub wall_s: f64,
    /// Requests answered (any status), and their latencies (ms) when answered at the first try.
    pub answered: usize,
    pub latencies_ms: Vec<f64>,
    /// Requests that met a dead server (during a kill) and were sent again.
    pub retried: usize,
    pub acknowledged: usize,
    pub undone: usize,
    pub bundles: usize,
    /// Acknowledged labels (not undone) missing from the store, and present more than once.
    pub lost: usize,
    pub duplicated: usize,
    /// Idle connections held at the end of the run (the misbehaving client reopens closed ones).
    pub idle_held: usize,
    /// Kills done, and the longest time the server was away (kill to listening again, ms).
    pub kills: usize,
    pub longest_away_ms: f64,
}

impl Report {
    /// The counts, without the latencies.
    pub fn summary(&self) -> String {
        format!(
            "{} answered ({} retried), {} acknowledged, {} undone, {} bundles, lost {}, duplicated {}, {} idle held, {} kills (longest away {:.0} ms)",
            self.answered,
            self.retried,
            self.acknowledged,
            self.undone,
            self.bundles,
            self.lost,
            self.duplicated,
            self.idle_held,
            self.kills,
            self.longest_away_ms
        )
    }

    /// The `p` quantile of the latencies (ms).
    pub fn quantile(&self, p: f64) -> f64 {
        quantile(&mut self.latencies_ms.clone(), p)
    }
}

/// The `p` quantile of `v` (sorted in place; the nearest rank), NaN when `v` is empty.
pub fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * p).round() as usize).copied().unwrap_or(f64::NAN)
}

fn start(plan: &Plan, bind: &str) -> anyhow::Result<(Child, u16)> {
    let mut child = Command::new(&plan.fpl)
        .args(["serve", "--project", &plan.project.to_string_lossy(), "--bind", bind])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()?;
    let port = client::port_of(&mut child)?;
    Ok((child, port))
}

/// One request, sent again while the server is down (a connection error); the answer and
/// whether it came at the first try.
fn call(
    port: u16,
    method: &str,
    path: &str,
    token: &str,
    body: &str,
    stop: &AtomicBool,
) -> Option<((u16, serde_json::Value), bool)> {
    let mut first = true;
    loop {
        match client::json(port, method, path, Some(token), body) {
            Ok(r) => return Some((r, first)),
            Err(_) if !stop.load(Ordering::Relaxed) => {
                first = false;
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => return None,
        }
    }
}

/// Runs `plan`; errors only when the run itself cannot go on.
#[allow(clippy::too_many_lines, reason = "one run: clients, the idle flood, the kills, the count")]
pub fn run(plan: &Plan) -> anyhow::Result<Report> {
    let (mut child, port) = start(plan, "127.0.0.1:0")?;
    let bind = format!("127.0.0.1:{port}");
    let stop = AtomicBool::new(false);
    let acked: Mutex<HashMap<String, String>> = Mutex::new(HashMap::new());
    let undone: Mutex<HashSet<String>> = Mutex::new(HashSet::new());
    let latencies = Mutex::new(Vec::new());
    let (answered, retried, bundles) = (AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0));
    let idle_held = AtomicU64::new(0);
    let kills = Mutex::new((0usize, 0.0f64));
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs_f64(plan.seconds);
    std::thread::scope(|scope| -> anyhow::Result<()> {
        // The misbehaving client: `idle` connections, reopened when the server closes them.
        scope.spawn(|| {
            let mut held: Vec<TcpStream> = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                held.retain(|s| {
                    let mut b = [0u8; 1];
                    let _ = s.set_nonblocking(true);
                    // Open while a read would block; closed (0 bytes) or reset otherwise.
                    matches!(std::io::Read::read(&mut &*s, &mut b), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock)
                });
                while held.len() < plan.idle {
                    match TcpStream::connect(("127.0.0.1", port)) {
                        Ok(s) => held.push(s),
                        Err(_) => break,
                    }
                }
                idle_held.store(held.len() as u64, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(200));
            }
        });
        for (c, token) in plan.tokens.iter().enumerate() {
            let (stop, acked, undone, latencies) = (&stop, &acked, &undone, &latencies);
            let (answered, retried, bundles) = (&answered, &retried, &bundles);
            scope.spawn(move || {
                let mut rng = fpl_core::rng::Rng::derive(0x10AD, c as u64);
                let note = |first: bool, t: Instant| {
                    answered.fetch_add(1, Ordering::Relaxed);
                    if first {
                        if let Ok(mut l) = latencies.lock() {
                            l.push(t.elapsed().as_secs_f64() * 1e3);
                        }
                    } else {
                        retried.fetch_add(1, Ordering::Relaxed);
                    }
                };
                for i in 0.. {
                    if Instant::now() >= deadline {
                        break;
                    }
                    let t = Instant::now();
                    let Some(((200, v), first)) = call(port, "GET", "/api/next", token, "", stop) else { break };
                    note(first, t);
                    let Some((a, b)) = client::pair_of(&v) else { break };
                    if rng.below(4) == 0 {
                        let t = Instant::now();
                        let path = format!("/api/bundle?a={a}&b={b}");
                        // A bundle answer is not JSON: the raw request.
                        if client::request(port, "GET", &path, Some(token), "").is_ok() {
                            bundles.fetch_add(1, Ordering::Relaxed);
                            note(true, t);
                        }
                    }
                    let sub = format!("load-{c}-{i}");
                    let body = client::submission(&sub, &a, &b, "speed", if rng.below(2) == 0 { "A" } else { "B" });
                    let t = Instant::now();
                    let Some(((status, v), first)) = call(port, "POST", "/api/submit", token, &body, stop) else {
                        break;
                    };
                    note(first, t);
                    if status != 200 {
                        continue; // the lease ran out during a restart and the pair went to another client
                    }
                    let Some(id) = v["id"].as_str().map(str::to_owned) else { continue };
                    if let Ok(mut m) = acked.lock() {
                        m.insert(format!("client{c}:{sub}"), id.clone());
                    }
                    if rng.below(8) == 0 {
                        let t = Instant::now();
                        let undo = serde_json::json!({ "id": id }).to_string();
                        if let Some(((status, v), first)) = call(port, "POST", "/api/undo", token, &undo, stop) {
                            note(first, t);
                            // 409: undone before the kill, its answer lost (either way it is undone),
                            // unless the pair's undos ran out (then the label stays).
                            let limit = v["error"].as_str().is_some_and(|e| e.contains("times already"));
                            if (status == 200 || (status == 409 && !limit))
                                && let Ok(mut u) = undone.lock()
                            {
                                u.insert(format!("client{c}:{sub}"));
                            }
                        }
                    }
                }
            });
        }
        // The kills, evenly spread; the server starts again on its port.
        for k in 1..=plan.kills {
            let away = Instant::now();
            let at = t0 + Duration::from_secs_f64(plan.seconds * k as f64 / (plan.kills + 1) as f64);
            std::thread::sleep(at.saturating_duration_since(Instant::now()));
            child.kill()?;
            child.wait()?;
            let mut tries = 0;
            child = loop {
                match start(plan, &bind) {
                    Ok((c, _)) => break c,
                    Err(_) if tries < 50 => {
                        tries += 1;
                        std::thread::sleep(Duration::from_millis(100));
                    }
                    Err(e) => return Err(e),
                }
            };
            if let Ok(mut k) = kills.lock() {
                k.0 += 1;
                k.1 = k.1.max(away.elapsed().as_secs_f64() * 1e3);
            }
        }
        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        // Clients stop at the deadline by themselves; the flood and any retry loop stop here.
        std::thread::sleep(Duration::from_secs(2));
        stop.store(true, Ordering::Relaxed);
        Ok(())
    })?;
    let wall_s = t0.elapsed().as_secs_f64();
    let _ = child.kill();
    let _ = child.wait();
    let store = fpl_core::data::PreferenceStore::open(&plan.project.join("preferences.jsonl"))?;
    let mut count: HashMap<&str, usize> = HashMap::new();
    for p in store.active_pairs() {
        *count.entry(p.submission.as_str()).or_default() += 1;
    }
    let (acked, undone) = (acked.into_inner().unwrap_or_default(), undone.into_inner().unwrap_or_default());
    let kept: Vec<&String> = acked.keys().filter(|s| !undone.contains(*s)).collect();
    let lost = kept.iter().filter(|s| !count.contains_key(s.as_str())).count();
    let duplicated = count.values().filter(|&&n| n > 1).count();
    Ok(Report {
        wall_s,
        answered: answered.load(Ordering::Relaxed) as usize,
        latencies_ms: latencies.into_inner().unwrap_or_default(),
        retried: retried.load(Ordering::Relaxed) as usize,
        acknowledged: acked.len(),
        undone: undone.len(),
        bundles: bundles.load(Ordering::Relaxed) as usize,
        lost,
        duplicated,
        idle_held: idle_held.load(Ordering::Relaxed) as usize,
        kills: kills.lock().map_or(0, |k| k.0),
        longest_away_ms: kills.lock().map_or(0.0, |k| k.1),
    })
}

/// A project of `episodes` demos with `clients` annotators in a new folder under `dir`; their
/// tokens.
pub fn project(dir: &Path, episodes: usize, clients: usize) -> anyhow::Result<(PathBuf, Vec<String>)> {
    let root = dir.join("project");
    crate::cli::demos::run(fpl_core::data::TaskKind::BimodalSquare, episodes, 0, &root, true)?;
    let file = super::annotators_path(&root);
    let tokens =
        (0..clients).map(|c| super::annotators::add(&file, &format!("client{c}"))).collect::<anyhow::Result<_>>()?;
    Ok((root, tokens))
}
