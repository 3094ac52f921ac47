//! `fpl bench serve`: `fpl serve` on a generated project, with concurrent clients on 127.0.0.1
//! that each ask for a pair and submit it, as fast as the server answers: submissions per second
//! (each fsynced before its answer), next-pair and submit latency, and the server's memory.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fpl_core::data::TaskKind;

use crate::serve::client;

/// Runs the benchmark; a table for BENCHMARKS.md.
pub fn serve(episodes: usize, clients: usize, seconds: f64) -> anyhow::Result<String> {
    anyhow::ensure!(clients >= 1 && episodes >= 2, "needs at least one client and two episodes");
    let dir = std::env::temp_dir().join(format!("fpl-bench-serve-{}", std::process::id()));
    let root = dir.join("project");
    super::demos::run(TaskKind::BimodalSquare, episodes, 0, &root, true)?;
    let (mut child, port, tokens) = start(&root, clients)?;
    let rss_idle = peak_kib(child.id(), "VmRSS");
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let t0 = Instant::now();
    let per_client: Vec<anyhow::Result<(Vec<f64>, Vec<f64>)>> = std::thread::scope(|scope| {
        let jobs: Vec<_> = tokens
            .iter()
            .enumerate()
            .map(|(c, token)| {
                scope.spawn(move || -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
                    let (mut next_ms, mut submit_ms) = (Vec::new(), Vec::new());
                    for i in 0.. {
                        if Instant::now() >= deadline {
                            break;
                        }
                        let t = Instant::now();
                        let (status, v) = client::json(port, "GET", "/api/next", Some(token), "")?;
                        next_ms.push(t.elapsed().as_secs_f64() * 1e3);
                        anyhow::ensure!(status == 200, "next: {status} {v}");
                        let Some((a, b)) = client::pair_of(&v) else { break };
                        let body = client::submission(&format!("bench-{c}-{i}"), &a, &b, "speed", "A");
                        let t = Instant::now();
                        let (status, v) = client::json(port, "POST", "/api/submit", Some(token), &body)?;
                        submit_ms.push(t.elapsed().as_secs_f64() * 1e3);
                        anyhow::ensure!(status == 200, "submit: {status} {v}");
                    }
                    Ok((next_ms, submit_ms))
                })
            })
            .collect();
        jobs.into_iter().map(|j| j.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a client panicked")))).collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let peak = peak_kib(child.id(), "VmHWM");
    let _ = child.kill();
    let _ = child.wait();
    let (mut next_ms, mut submit_ms) = (Vec::new(), Vec::new());
    for r in per_client {
        let (n, s) = r?;
        next_ms.extend(n);
        submit_ms.extend(s);
    }
    let stored = fpl_core::data::PreferenceStore::open(&root.join("preferences.jsonl"))?.active_pairs().len();
    std::fs::remove_dir_all(&dir).ok();
    anyhow::ensure!(stored == submit_ms.len(), "{} submissions answered, {stored} in the store", submit_ms.len());
    let q = crate::serve::load::quantile;
    let mb = |k: Option<u64>| k.map_or_else(|| "–".into(), |k| format!("{:.1}", k as f64 / 1024.0));
    Ok(format!(
        "fpl serve, {episodes}-episode project, {clients} concurrent clients on 127.0.0.1, {wall:.1} s\n\n\
         | figure | value |\n|---|---|\n\
         | submissions/s (each fsynced before its answer) | {:.1} |\n\
         | submissions stored | {stored} |\n\
         | next pair, p50 / p99 ms | {:.2} / {:.2} |\n\
         | submit, p50 / p99 ms | {:.2} / {:.2} |\n\
         | server memory idle / peak, MiB | {} / {} |\n",
        submit_ms.len() as f64 / wall,
        q(&mut next_ms, 0.5),
        q(&mut next_ms, 0.99),
        q(&mut submit_ms, 0.5),
        q(&mut submit_ms, 0.99),
        mb(rss_idle),
        mb(peak),
    ))
}

/// `fpl bench serve-faults`: [`crate::serve::load`] on a 300-episode project; a table for
/// BENCHMARKS.md.
pub fn faults(clients: usize, seconds: f64, idle: usize, kills: usize) -> anyhow::Result<String> {
    let dir = std::env::temp_dir().join(format!("fpl-bench-faults-{}", std::process::id()));
    let (project, tokens) = crate::serve::load::project(&dir, 300, clients)?;
    let plan = crate::serve::load::Plan { fpl: std::env::current_exe()?, project, tokens, seconds, idle, kills };
    let r = crate::serve::load::run(&plan)?;
    std::fs::remove_dir_all(&dir).ok();
    Ok(format!(
        "fpl serve under load and faults: {clients} clients on 127.0.0.1 for {seconds:.0} s, {idle} idle \
         connections held open, {kills} SIGKILLs of the server (restarted on its port)\n\n\
         | figure | value |\n|---|---|\n\
         | requests answered (next, bundle, submit, undo) | {} ({:.1}/s) |\n\
         | latency at the first try, p50 / p99 ms | {:.2} / {:.2} |\n\
         | requests sent again after a kill | {} |\n\
         | submissions acknowledged / undone | {} / {} |\n\
         | bundles | {} |\n\
         | acknowledged labels lost / duplicated | {} / {} |\n\
         | idle connections held at the end | {} |\n",
        r.answered,
        r.answered as f64 / r.wall_s,
        r.quantile(0.5),
        r.quantile(0.99),
        r.retried,
        r.acknowledged,
        r.undone,
        r.bundles,
        r.lost,
        r.duplicated,
        r.idle_held,
    ))
}

/// `clients` annotators added to the project at `root` and `fpl serve` started on it (this
/// binary, a free port on 127.0.0.1): the server, its port and the tokens.
pub(super) fn start(root: &std::path::Path, clients: usize) -> anyhow::Result<(std::process::Child, u16, Vec<String>)> {
    let file = crate::serve::annotators_path(root);
    let tokens: Vec<String> = (0..clients)
        .map(|c| crate::serve::annotators::add(&file, &format!("client{c}")))
        .collect::<anyhow::Result<_>>()?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["serve", "--project", &root.to_string_lossy(), "--bind", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()?;
    let port = client::port_of(&mut child)?;
    Ok((child, port, tokens))
}

/// A memory field of the server's /proc status, in KiB.
fn peak_kib(pid: u32, field: &str) -> Option<u64> {
    fpl_core::data::status_kib(&pid.to_string(), field)
}
