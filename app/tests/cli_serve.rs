//! `fpl serve` as annotators' browsers use it, over real HTTP on 127.0.0.1: two annotators label
//! at once and never see the same pair, an undo takes back only its own person's pair, a retry
//! after a lost answer stores one judgement, a kill -9 during a burst loses no answered
//! submission, and bad requests are refused with a 4xx while nothing is written.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::collections::HashSet;
use std::io::Write as _;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use fpl_app::serve::client::{self, submission};
use fpl_core::data::PreferenceStore;
use fpl_core::oracle::sampler_key;
use fpl_tests::fuzz;

fn fpl(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fpl"));
    c.args(args);
    c
}

/// A project of `n` demos with annotators `names`; their tokens in that order.
fn project(dir: &Path, n: usize, names: &[&str]) -> Vec<String> {
    common::small_project(dir, n);
    names
        .iter()
        .map(|name| {
            let out = fpl(&["serve", "add-annotator", name, "--project", dir.to_str().unwrap()]).output().unwrap();
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let text = String::from_utf8(out.stdout).unwrap();
            let token = text.lines().find_map(|l| l.strip_prefix("token ")).unwrap().to_owned();
            assert!(text.contains(&format!("?token={token}")), "{text}");
            token
        })
        .collect()
}

/// A running server and its port.
struct Server {
    child: Child,
    port: u16,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(dir: &Path, extra: &[&str]) -> Server {
    let mut child = fpl(&[&["serve", "--project", dir.to_str().unwrap(), "--bind", "127.0.0.1:0"], extra].concat())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let port = client::port_of(&mut child).unwrap();
    Server { child, port }
}

/// One request; the status and the body.
fn http(port: u16, method: &str, path: &str, token: Option<&str>, body: &str) -> (u16, Vec<u8>) {
    client::request(port, method, path, token, body).unwrap_or_else(|e| panic!("{method} {path}: {e}"))
}

fn json(port: u16, method: &str, path: &str, token: Option<&str>, body: &str) -> (u16, serde_json::Value) {
    client::json(port, method, path, token, body).unwrap_or_else(|e| panic!("{method} {path}: {e}"))
}

/// The annotator's next pair.
fn next(port: u16, token: &str) -> Option<(String, String)> {
    let (status, v) = json(port, "GET", "/api/next", Some(token), "");
    assert_eq!(status, 200, "{v}");
    client::pair_of(&v)
}

fn active(dir: &Path) -> Vec<fpl_core::data::PairRecord> {
    PreferenceStore::open(&dir.join("preferences.jsonl")).unwrap().active_pairs().into_iter().cloned().collect()
}

fn temp() -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("p");
    (t, dir)
}

#[test]
fn two_annotators_label_at_once_and_undo_only_their_own() {
    let (_t, dir) = temp();
    let tokens = project(&dir, 8, &["ann", "bob"]);
    let server = serve(&dir, &[]);
    let port = server.port;
    let handed = Arc::new(Mutex::new(Vec::new()));
    std::thread::scope(|scope| {
        for (who, token) in ["ann", "bob"].iter().zip(&tokens) {
            let handed = Arc::clone(&handed);
            scope.spawn(move || {
                for i in 0..5 {
                    let (a, b) = next(port, token).unwrap();
                    // The pair's bundle: its two episodes, for the web build.
                    let (status, bytes) = http(port, "GET", &format!("/api/bundle?a={a}&b={b}"), Some(token), "");
                    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&bytes));
                    let bundle = fpl_app::bundle::parse_bundle(&bytes).unwrap();
                    assert_eq!(bundle.episodes.len(), 2);
                    let body = submission(&format!("{who}-{i}"), &a, &b, "speed", "A");
                    let (status, v) = json(port, "POST", "/api/submit", Some(token), &body);
                    assert_eq!(status, 200, "{v}");
                    assert_eq!(v["repeated"], false);
                    handed.lock().unwrap().push((*who, sampler_key(&a, &b)));
                }
            });
        }
    });
    let stored = active(&dir);
    assert_eq!(stored.len(), 10);
    for who in ["ann", "bob"] {
        assert_eq!(stored.iter().filter(|p| p.annotator == who).count(), 5, "{who}");
    }
    let keys: HashSet<_> = stored.iter().map(|p| sampler_key(&p.a, &p.b)).collect();
    assert_eq!(keys.len(), 10, "a pair was shown to both annotators with overlap 1");
    for (who, key) in handed.lock().unwrap().iter() {
        assert!(stored.iter().any(|p| p.annotator == *who && sampler_key(&p.a, &p.b) == *key));
    }
    let (_, me) = json(port, "GET", "/api/me", Some(&tokens[0]), "");
    assert_eq!(
        (me["annotator"].as_str(), me["pairs"].as_u64(), me["labels"].as_u64()),
        (Some("ann"), Some(5), Some(5))
    );

    // bob's undo retracts bob's newest pair only, and hands it back to bob.
    let bobs_last = stored.iter().rev().find(|p| p.annotator == "bob").unwrap().clone();
    for unnamed in ["", "{}"] {
        let (status, v) = json(port, "POST", "/api/undo", Some(&tokens[1]), unnamed);
        assert_eq!(status, 400, "an undo without the pair's id: {v}");
    }
    assert_eq!(active(&dir).len(), 10, "an undo without an id took a pair back");
    let bobs = serde_json::json!({ "id": bobs_last.id }).to_string();
    let (status, v) = json(port, "POST", "/api/undo", Some(&tokens[1]), &bobs);
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["undone"]["id"], bobs_last.id.as_str());
    let after = active(&dir);
    assert_eq!(after.len(), 9);
    assert_eq!(after.iter().filter(|p| p.annotator == "ann").count(), 5);
    let (a, b) = next(port, &tokens[1]).unwrap();
    assert_eq!(sampler_key(&a, &b), sampler_key(&bobs_last.a, &bobs_last.b), "the undone pair comes back to bob");
    // An undo names its pair: bob cannot take back ann's, and ann's repeated undo takes back one.
    let anns_last = after.iter().rev().find(|p| p.annotator == "ann").unwrap().id.clone();
    let by_id = serde_json::json!({ "id": anns_last }).to_string();
    let (status, _) = json(port, "POST", "/api/undo", Some(&tokens[1]), &by_id);
    assert_eq!(status, 409, "bob undid ann's pair");
    let (status, v) = json(port, "POST", "/api/undo", Some(&tokens[0]), &by_id);
    assert_eq!((status, v["undone"]["id"].as_str()), (200, Some(anns_last.as_str())));
    let (status, _) = json(port, "POST", "/api/undo", Some(&tokens[0]), &by_id);
    assert_eq!(status, 409, "the same undo again");
    assert_eq!(active(&dir).iter().filter(|p| p.annotator == "ann").count(), 4);
    let (_, vocab) = json(port, "GET", "/api/vocabulary", Some(&tokens[0]), "");
    assert_eq!(vocab["axes"][0]["axis"], "speed");
    assert_eq!(vocab["axes"][0]["annotators"], 2);
}

#[test]
fn a_retry_after_a_lost_answer_stores_one_judgement() {
    let (_t, dir) = temp();
    let tokens = project(&dir, 6, &["ann"]);
    let server = serve(&dir, &[]);
    let (a, b) = next(server.port, &tokens[0]).unwrap();
    let body = submission("lost-answer", &a, &b, "speed", "B");
    // Send the submission and hang up without reading the answer.
    {
        let mut s = TcpStream::connect(("127.0.0.1", server.port)).unwrap();
        let req = format!(
            "POST /api/submit HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {}\r\nContent-Length: {}\r\n\r\n{body}",
            tokens[0],
            body.len()
        );
        s.write_all(req.as_bytes()).unwrap();
        s.shutdown(std::net::Shutdown::Both).unwrap();
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let (status, v) = json(server.port, "POST", "/api/submit", Some(&tokens[0]), &body);
    assert_eq!(status, 200, "{v}");
    let stored = active(&dir);
    assert_eq!(stored.iter().filter(|p| p.submission == "ann:lost-answer").count(), 1, "{stored:?}");
    assert_eq!(stored.len(), 1);
    // And once more: the same id again is still one judgement.
    let (_, again) = json(server.port, "POST", "/api/submit", Some(&tokens[0]), &body);
    assert_eq!(again["repeated"], true);
    assert_eq!(active(&dir).len(), 1);
}

#[test]
fn kill_9_during_a_burst_keeps_every_answered_submission() {
    let (_t, dir) = temp();
    let names = ["c0", "c1", "c2", "c3"];
    let tokens = project(&dir, 16, &names);
    let mut server = serve(&dir, &[]);
    let port = server.port;
    let answered = Arc::new(Mutex::new(Vec::new()));
    let count = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for (c, token) in tokens.iter().enumerate() {
            let (answered, count) = (Arc::clone(&answered), &count);
            scope.spawn(move || {
                for i in 0..1000 {
                    // Any failure means the server is gone: stop.
                    let Ok((200, v)) = client::json(port, "GET", "/api/next", Some(token), "") else { return };
                    let Some((a, b)) = client::pair_of(&v) else { return };
                    let id = format!("burst-{c}-{i}");
                    let body = submission(&id, &a, &b, "speed", "A");
                    let Ok((200, _)) = client::request(port, "POST", "/api/submit", Some(token), &body) else { return };
                    answered.lock().unwrap().push(id);
                    count.fetch_add(1, Ordering::SeqCst);
                }
            });
        }
        let start = std::time::Instant::now();
        while count.load(Ordering::SeqCst) < 30 {
            assert!(start.elapsed().as_secs() < 60, "the clients stopped before 30 answers");
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        server.child.kill().unwrap(); // SIGKILL
        server.child.wait().unwrap();
    });
    let answered = answered.lock().unwrap().clone();
    assert!(answered.len() >= 30);
    let stored: HashSet<String> = active(&dir).into_iter().map(|p| p.submission).collect();
    for id in &answered {
        let c = &id["burst-".len()..id.rfind('-').unwrap()];
        assert!(stored.contains(&format!("c{c}:{id}")), "submission {id} was answered 200 but is not in the store");
    }
    // The store opens and the server starts and serves again.
    let again = serve(&dir, &[]);
    assert!(next(again.port, &tokens[0]).is_some());
}

#[test]
fn bad_requests_get_a_4xx_and_write_nothing() {
    let (_t, dir) = temp();
    let tokens = project(&dir, 6, &["ann", "bob"]);
    let server = serve(&dir, &["--lease", "1s"]);
    let port = server.port;
    let (a, b) = next(port, &tokens[0]).unwrap();
    let store = dir.join("preferences.jsonl");
    let before = std::fs::read(&store).unwrap_or_default();
    let long_axis = "x".repeat(10_000);
    let cases: Vec<(&str, Option<&str>, String, u16)> = vec![
        ("wrong token", Some("0123456789abcdef0123456789abcdef"), submission("s1", &a, &b, "speed", "A"), 401),
        ("no token", None, submission("s1", &a, &b, "speed", "A"), 401),
        ("unknown episode", Some(&tokens[0]), submission("s2", &a, "demo-99999", "speed", "A"), 404),
        ("not the annotator's pair", Some(&tokens[1]), submission("s3", &a, &b, "speed", "A"), 409),
        ("axis of 10 kB", Some(&tokens[0]), submission("s4", &a, &b, &long_axis, "A"), 400),
        ("verdict not A/B/Equal", Some(&tokens[0]), submission("s5", &a, &b, "speed", "C"), 400),
        ("malformed JSON", Some(&tokens[0]), "{\"submission\": \"s6\", \"a\": ".into(), 400),
        (
            "no labels",
            Some(&tokens[0]),
            serde_json::json!({"submission": "s7", "a": a, "b": b, "labels": []}).to_string(),
            400,
        ),
        (
            "a mark past the episode",
            Some(&tokens[0]),
            serde_json::json!({"submission": "s8", "a": a, "b": b, "labels": [
                {"axis": "speed", "verdict": "A", "marks": [{"side": "b", "step": 99_999}]}
            ]})
            .to_string(),
            400,
        ),
    ];
    for (what, token, body, want) in &cases {
        let (status, bytes) = http(port, "POST", "/api/submit", *token, body);
        assert_eq!(status, *want, "{what}: {}", String::from_utf8_lossy(&bytes));
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap_or_default();
        assert!(
            v["error"].as_str().is_some_and(|m| !m.is_empty()),
            "{what}: no message: {}",
            String::from_utf8_lossy(&bytes)
        );
    }
    let (status, _) = http(port, "GET", "/api/next", None, "");
    assert_eq!(status, 401);
    let (status, _) = http(port, "GET", &format!("/api/bundle?a={a}&b={b}"), Some(&tokens[1]), "");
    assert_eq!(status, 409, "a bundle only for the pair's holder");
    assert_eq!(std::fs::read(&store).unwrap_or_default(), before, "a refused request wrote to the store");
    // The server still serves: the good submission is stored, with its marks.
    let good = serde_json::json!({"submission": "good", "a": a, "b": b, "labels": [
        {"axis": "speed", "verdict": "A", "seconds": 1.5, "marks": [{"side": "a", "step": 3}, {"side": "b", "step": 2, "end": 4}]}
    ]});
    let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[0]), &good.to_string());
    assert_eq!(status, 200, "{v}");
    let stored = active(&dir);
    assert_eq!(stored.len(), 1);
    let want = vec![
        fpl_core::data::Mark { side: fpl_core::data::Side::A, step: 3, end: None },
        fpl_core::data::Mark { side: fpl_core::data::Side::B, step: 2, end: Some(4) },
    ];
    assert_eq!(stored[0].labels[0].marks, want);
    // A lease that runs out: a late answer nobody else took is kept...
    let (c, d) = next(port, &tokens[0]).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1300));
    let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[0]), &submission("late", &c, &d, "speed", "A"));
    assert_eq!(status, 200, "a late answer to a pair nobody took: {v}");
    // ... and once someone else has the pair, it is refused.
    let (e, f) = next(port, &tokens[0]).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1300));
    let mut got = Vec::new();
    while let Some(p) = next(port, &tokens[1]) {
        got.push(sampler_key(&p.0, &p.1));
        let id = format!("bob-{}", got.len());
        let (status, v) =
            json(port, "POST", "/api/submit", Some(&tokens[1]), &submission(&id, &p.0, &p.1, "speed", "A"));
        assert_eq!(status, 200, "{v}");
    }
    assert!(got.contains(&sampler_key(&e, &f)), "the expired pair went back to the pool");
    let (status, _) = json(port, "POST", "/api/submit", Some(&tokens[0]), &submission("later", &e, &f, "speed", "A"));
    assert_eq!(status, 409, "a late answer to a lease someone else took over is refused");
}

/// Clients that do not play by the rules: a pair the server never handed them, a submission
/// replayed after its undo, a wrong token with a large body announced (refused before the body is
/// read), a body over the limit, a server-side failure (its answer names no server path), and a
/// web folder that would serve the project's files.
#[test]
fn hostile_clients_are_refused() {
    let (_t, dir) = temp();
    let tokens = project(&dir, 6, &["ann", "bob"]);
    let server = serve(&dir, &[]);
    let port = server.port;
    let (a, b) = next(port, &tokens[0]).unwrap();
    // A pair nobody holds but that was never handed to bob.
    let ids: Vec<String> =
        fpl_core::data::Project::open(&dir).unwrap().episodes().iter().map(|m| m.id.clone()).collect();
    let (x, y) = ids
        .iter()
        .flat_map(|x| ids.iter().map(move |y| (x, y)))
        .find(|(x, y)| x < y && sampler_key(x, y) != sampler_key(&a, &b))
        .unwrap();
    let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[1]), &submission("pick", x, y, "speed", "A"));
    assert_eq!(status, 409, "a pair never handed out: {v}");
    // A submission replayed after its undo is not stored again.
    let body = submission("replay", &a, &b, "speed", "B");
    let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[0]), &body);
    assert_eq!(status, 200, "{v}");
    let undo = serde_json::json!({ "id": v["id"] }).to_string();
    assert_eq!(json(port, "POST", "/api/undo", Some(&tokens[0]), &undo).0, 200);
    let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[0]), &body);
    assert_eq!(status, 409, "a replay after undo: {v}");
    assert!(active(&dir).is_empty());
    // A submit-undo loop on one pair ends: with the undo above, the third turn's undo is the
    // fourth on the pair and is refused; that label stays.
    for turn in 1..=3 {
        let body = submission(&format!("loop-{turn}"), &a, &b, "speed", "A");
        let (status, v) = json(port, "POST", "/api/submit", Some(&tokens[0]), &body);
        assert_eq!(status, 200, "{v}");
        let undo = serde_json::json!({ "id": v["id"] }).to_string();
        let (status, v) = json(port, "POST", "/api/undo", Some(&tokens[0]), &undo);
        if turn < 3 {
            assert_eq!(status, 200, "undo {turn}: {v}");
        } else {
            assert_eq!(status, 409, "undo {turn}: {v}");
            assert!(v["error"].as_str().is_some_and(|e| e.contains("3 times")), "{v}");
        }
    }
    assert_eq!(active(&dir).len(), 1, "the label after the last allowed undo stays");
    // A wrong token with 2 MB announced and no body sent: answered 401 without waiting for it.
    {
        use std::io::Read as _;
        let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_secs(10))).unwrap();
        let head = "POST /api/submit HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer 0123456789abcdef0123\r\n\
                    Content-Type: application/json\r\nContent-Length: 2000000\r\n\r\n";
        s.write_all(head.as_bytes()).unwrap();
        let mut answer = [0u8; 64];
        let n = s.read(&mut answer).expect("the server answers before the body arrives");
        let line = String::from_utf8_lossy(&answer[..n]).into_owned();
        assert!(line.starts_with("HTTP/1.1 401"), "{line}");
    }
    // A body over the limit, with a good token.
    let big = format!("{{\"submission\": \"{}\"}}", "x".repeat(100 * 1024));
    assert_eq!(http(port, "POST", "/api/submit", Some(&tokens[0]), &big).0, 413);
    // A server-side failure: the pair's episode file is gone; the answer names no server path.
    let (c, d) = next(port, &tokens[0]).unwrap();
    std::fs::remove_file(dir.join("episodes").join(format!("{c}.safetensors"))).unwrap();
    let (status, bytes) = http(port, "GET", &format!("/api/bundle?a={c}&b={d}"), Some(&tokens[0]), "");
    let text = String::from_utf8_lossy(&bytes);
    assert_eq!(status, 500, "{text}");
    let root = dir.canonicalize().unwrap();
    assert!(!text.contains(dir.to_str().unwrap()) && !text.contains(root.to_str().unwrap()), "{text}");
    assert!(text.contains("log"), "{text}");
    drop(server);
    // The web folder may not be the project, nor hold it.
    for web in [dir.clone(), dir.parent().unwrap().to_path_buf()] {
        let out = fpl(&[
            "serve",
            "--project",
            dir.to_str().unwrap(),
            "--bind",
            "127.0.0.1:0",
            "--web",
            web.to_str().unwrap(),
        ])
        .output()
        .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("served without a token"), "{err}");
    }
}

/// Connections that send half a request and then nothing are closed after `--idle`, and while
/// `--max-connections` of them are open a further client waits in the queue instead of being
/// served beside them: it is answered once they are closed (they were held forever).
#[test]
fn silent_connections_are_closed_and_surplus_ones_wait() {
    use std::io::Read as _;
    let (_t, dir) = temp();
    let tokens = project(&dir, 4, &["ann"]);
    let server = serve(&dir, &["--idle", "1s", "--max-connections", "4"]);
    let port = server.port;
    let started = std::time::Instant::now();
    let mut silent: Vec<TcpStream> = (0..4)
        .map(|_| {
            let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
            s.write_all(b"GET /api/me HTTP/1.1\r\nHost: 127.0.0.1\r\n").unwrap();
            s.set_read_timeout(Some(std::time::Duration::from_secs(10))).unwrap();
            s
        })
        .collect();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let (status, v) = json(port, "GET", "/api/me", Some(&tokens[0]), "");
    let waited = started.elapsed();
    assert_eq!(status, 200, "{v}");
    assert!(waited >= std::time::Duration::from_millis(900), "served beside 4 open connections after {waited:?}");
    assert!(waited < std::time::Duration::from_secs(8), "{waited:?}");
    for s in &mut silent {
        let mut buf = [0u8; 256];
        // Closed by the server: end of file (or a reset), never the 10 s read timeout.
        if let Err(e) = s.read(&mut buf).map(|_| ()) {
            assert!(e.kind() != std::io::ErrorKind::WouldBlock && e.kind() != std::io::ErrorKind::TimedOut, "{e}");
        }
    }
    assert!(started.elapsed() < std::time::Duration::from_secs(8), "the silent connections stayed open");
}

/// Mutated requests against a running server (methods, paths, headers and bodies, by value and
/// by byte): each is answered with a status line under 500 or the connection is closed, within
/// the fuzzer's time limit; afterwards the server still answers, the store reads without a
/// problem line and every stored pair is valid. 2 000 cases here, `scripts/fuzz.sh` runs more.
#[test]
fn mutated_requests_are_answered_or_closed_and_the_store_stays_whole() {
    use std::io::Read as _;
    let (_t, dir) = temp();
    let tokens = project(&dir, 6, &["ann"]);
    let server = serve(&dir, &["--idle", "1s"]);
    let port = server.port;
    let (a, b) = next(port, &tokens[0]).unwrap();
    let submit = serde_json::json!({"submission": "seed", "a": a, "b": b, "started_unix_ms": 1, "labels": [
        {"axis": "speed", "verdict": "A", "seconds": 1.5, "marks": [{"side": "a", "step": 3}]}
    ]});
    let undo = serde_json::json!({"id": "p-000001"});
    let methods = ["GET", "POST", "PUT", "DELETE", "HEAD", "OPTIONS", "PATCH", "GE T", ""];
    let paths = [
        "/api/next".to_owned(),
        format!("/api/bundle?a={a}&b={b}"),
        format!("/api/frame?episode={a}&camera=0&t=2"),
        "/api/submit".to_owned(),
        "/api/undo".to_owned(),
        "/api/me".to_owned(),
        "/api/vocabulary".to_owned(),
        "/".to_owned(),
        "/annotators.txt".to_owned(),
        "/../preferences.jsonl".to_owned(),
        "/%2e%2e/annotators.txt".to_owned(),
    ];
    let send = |raw: &[u8]| -> bool {
        let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_millis(1500))).unwrap();
        let _ = s.write_all(raw);
        let _ = s.shutdown(std::net::Shutdown::Write);
        let mut answer = Vec::new();
        let _ = s.read_to_end(&mut answer);
        if answer.is_empty() {
            return false; // closed without an answer: a malformed request
        }
        let head = String::from_utf8_lossy(&answer[..answer.len().min(64)]).into_owned();
        // An HTTP/1.0 request is answered in HTTP/1.0.
        let code: u16 = head
            .strip_prefix("HTTP/1.1 ")
            .or_else(|| head.strip_prefix("HTTP/1.0 "))
            .and_then(|r| r.get(..3))
            .and_then(|c| c.parse().ok())
            .unwrap_or_else(|| panic!("not an HTTP answer: {head:?}"));
        assert!(code < 500, "a server error for {:?}: {head}", String::from_utf8_lossy(&raw[..raw.len().min(300)]));
        (200..300).contains(&code)
    };
    fuzz::run("serve-api", fuzz::cases(2000), &mut |_, raw| send(raw), &mut |m, keep| {
        let method = methods[m.below(methods.len())];
        let path = &paths[m.below(paths.len())];
        let body = match m.below(3) {
            0 => m.json_text(&submit),
            1 => m.json_text(&undo),
            _ => Vec::new(),
        };
        let auth = match m.below(4) {
            0 => String::new(),
            1 => "Authorization: Bearer 0123456789abcdef0123456789abcdef\r\n".to_owned(),
            _ => format!("Authorization: Bearer {}\r\n", tokens[0]),
        };
        let length = match m.below(5) {
            0 => String::new(),
            1 => format!("Content-Length: {}\r\n", body.len() + 10),
            2 => "Content-Length: 18446744073709551616\r\n".to_owned(),
            _ => format!("Content-Length: {}\r\n", body.len()),
        };
        let mut raw = format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{auth}{length}Content-Type: application/json\r\n\r\n"
        )
        .into_bytes();
        raw.extend_from_slice(&body);
        if m.below(4) == 0 {
            raw = m.bytes(&raw);
        }
        keep("request", raw.clone());
        send(&raw)
    });
    let (status, v) = json(port, "GET", "/api/me", Some(&tokens[0]), "");
    assert_eq!(status, 200, "{v}");
    for secret in ["/annotators.txt", "/preferences.jsonl"] {
        assert_eq!(http(port, "GET", secret, None, "").0, 404, "{secret} is served");
    }
    let store = PreferenceStore::open(&dir.join("preferences.jsonl")).unwrap();
    assert!(store.problems().is_empty(), "{:?}", store.problems());
    for p in store.active_pairs() {
        fpl_core::data::validate_pair(p).unwrap();
    }
}

/// The load and fault run, short: 8 clients for 12 s, 200 idle connections held open, the server
/// SIGKILLed twice. Every acknowledged label that was not undone is in the store exactly once,
/// and the clients kept being answered (their latencies are `fpl bench serve-faults`' business).
#[test]
fn under_load_idle_flood_and_two_kills_no_acknowledged_label_is_lost_or_doubled() {
    let t = tempfile::tempdir().unwrap();
    let (project, tokens) = fpl_app::serve::load::project(t.path(), 40, 8).unwrap();
    let plan = fpl_app::serve::load::Plan {
        fpl: PathBuf::from(env!("CARGO_BIN_EXE_fpl")),
        project,
        tokens,
        seconds: 12.0,
        idle: 200,
        kills: 2,
    };
    let r = fpl_app::serve::load::run(&plan).unwrap();
    let said = r.summary();
    assert_eq!(r.kills, 2, "{said}");
    assert!(r.acknowledged >= 20 && r.undone >= 1 && r.bundles >= 1, "{said}");
    assert_eq!((r.lost, r.duplicated), (0, 0), "{said}");
    assert!(r.idle_held >= 100, "the idle connections were not held: {said}");
}
