//! Test helper: appends preference pairs to a store in a loop and prints each id once the
//! append has returned (is on disk), after a first line "ready" once the store is open. Used by
//! the crash-safety and concurrency tests.
//! Usage: `store_writer STORE ANNOTATOR COUNT` (COUNT 0 = until killed).
#![allow(clippy::print_stdout, reason = "acks go to stdout for the parent test")]

use std::io::Write as _;

use fpl_core::data::{AxisLabel, PairRecord, PreferenceStore, Verdict, now_unix_ms};

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(annotator), Some(count)) =
        (args.get(1), args.get(2), args.get(3).and_then(|c| c.parse::<usize>().ok()))
    else {
        eprintln!("usage: store_writer STORE ANNOTATOR COUNT");
        return std::process::ExitCode::FAILURE;
    };
    let mut store = match PreferenceStore::open(std::path::Path::new(path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let mut out = std::io::stdout().lock();
    // The parent times its kill from this line: the store is open, appends begin.
    if writeln!(out, "ready").and_then(|()| out.flush()).is_err() {
        return std::process::ExitCode::FAILURE;
    }
    let mut i = 0usize;
    while count == 0 || i < count {
        let t = now_unix_ms();
        // Long axis texts (three lines in four 400 kB) make kills land mid-write too.
        let pair = PairRecord {
            id: String::new(),
            annotator: annotator.clone(),
            a: format!("demo-{:05}", i % 97),
            b: format!("demo-{:05}", (i * 7 + 3) % 97),
            started_unix_ms: t,
            ended_unix_ms: t,
            labels: vec![
                AxisLabel { axis: "speed".into(), verdict: Verdict::A, seconds: 1.5, marks: Vec::new() },
                AxisLabel {
                    axis: format!("long axis {i} {}", "x".repeat(if i.is_multiple_of(4) { 2000 } else { 400_000 })),
                    verdict: Verdict::Equal,
                    seconds: 0.5,
                    marks: Vec::new(),
                },
            ],
            submission: String::new(),
            content: Vec::new(),
        };
        match store.append_pair(pair) {
            Ok(p) => {
                if writeln!(out, "{}", p.id).and_then(|()| out.flush()).is_err() {
                    return std::process::ExitCode::FAILURE;
                }
            }
            Err(e) => {
                eprintln!("{e}");
                return std::process::ExitCode::FAILURE;
            }
        }
        i += 1;
    }
    std::process::ExitCode::SUCCESS
}
