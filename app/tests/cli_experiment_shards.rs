//! `fpl experiment plan / run-unit / merge` as separate `fpl` processes, as a cluster runs them:
//! three shards give the single-process run's results.csv byte for byte; two processes on the
//! same shard compute every unit and stage once; a shard killed with SIGKILL mid-unit is rerun
//! to the same results without rebuilding a finished stage; settings that differ from the plan
//! are refused.
#![allow(clippy::unwrap_used, reason = "tests")]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Output};

const SETTINGS: &[&str] = &[
    "--task",
    "bimodal-square",
    "--seeds",
    "2",
    "--methods",
    "bc,filtered-bc,fpl",
    "--demos",
    "12",
    "--pairs",
    "10",
    "--rollouts",
    "2",
    "--eval-episodes",
    "2",
    "--policy-steps",
    "40",
    "--reward-epochs",
    "2",
];

fn fpl(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fpl"));
    c.args(args);
    c
}

fn ok(mut c: Command) -> Output {
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{c:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn dir_arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn plan(out: &Path) {
    ok(fpl(&[&["experiment", "plan", "--out", dir_arg(out)], SETTINGS].concat()));
}

fn shard(out: &Path, k: usize, n: usize) -> Child {
    fpl(&["experiment", "run-unit", "--out", dir_arg(out), "--shard", &format!("{k}/{n}")])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

fn merge(out: &Path) -> String {
    ok(fpl(&["experiment", "merge", "--out", dir_arg(out)]));
    std::fs::read_to_string(out.join("results.csv")).unwrap()
}

/// How many lines of `out/<file>` name each `key` value.
fn counts(out: &Path, file: &str, key: &str) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for line in std::fs::read_to_string(out.join(file)).unwrap_or_default().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        *m.entry(v[key].as_str().unwrap().to_owned()).or_default() += 1;
    }
    m
}

#[test]
fn shards_in_separate_processes_match_the_single_run_and_compute_everything_once() {
    let dir = tempfile::tempdir().unwrap();
    let single = dir.path().join("single");
    ok(fpl(&[&["experiment", "--out", dir_arg(&single)], SETTINGS].concat()));
    let expected = std::fs::read_to_string(single.join("results.csv")).unwrap();
    assert_eq!(expected.lines().filter(|l| l.contains(",throughput,")).count(), 3 * 2 * 2, "{expected}");

    // Three shards at once.
    let three = dir.path().join("three");
    plan(&three);
    let children: Vec<Child> = (0..3).map(|k| shard(&three, k, 3)).collect();
    for mut c in children {
        assert!(c.wait().unwrap().success());
    }
    assert_eq!(merge(&three), expected, "3 shards against 1 process");
    let status = String::from_utf8(ok(fpl(&["experiment", "status", "--out", dir_arg(&three)])).stdout).unwrap();
    assert!(status.contains("6 units: 6 done, 0 running, 0 to do") && status.contains(" s on "), "{status}");
    // 2 seeds x (demos, the BC policy, the labelled FPL project, Filtered BC's rollouts).
    let stages = counts(&three, "stages.jsonl", "stage");
    assert_eq!(stages.len(), 8, "{stages:?}");
    assert!(stages.values().all(|&n| n == 1), "a stage built twice: {stages:?}");
    let wall: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(three.join("wall_time.jsonl")).unwrap().lines().last().unwrap())
            .unwrap();
    assert_eq!((wall["processes"].as_u64(), wall["units_computed"].as_u64()), (Some(3), Some(6)), "{wall}");
    assert!(wall["job_seconds"].as_f64().unwrap() > wall["wall_seconds"].as_f64().unwrap(), "{wall}");

    // Two processes given the same shard: both succeed, every unit and stage computed once.
    let twice = dir.path().join("twice");
    plan(&twice);
    let (mut a, mut b) = (shard(&twice, 0, 1), shard(&twice, 0, 1));
    assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
    let units = counts(&twice, "units.jsonl", "unit");
    assert_eq!(units.len(), 6, "{units:?}");
    assert!(units.values().all(|&n| n == 1), "a unit computed twice: {units:?}");
    assert!(counts(&twice, "stages.jsonl", "stage").values().all(|&n| n == 1));
    assert_eq!(merge(&twice), expected);

    // SIGKILL in the middle of a unit (after the first stage is finished), then the shard again.
    let killed = dir.path().join("killed");
    plan(&killed);
    let mut c = shard(&killed, 0, 1);
    let start = std::time::Instant::now();
    while counts(&killed, "stages.jsonl", "stage").is_empty() {
        assert!(start.elapsed().as_secs() < 120, "no stage finished in two minutes");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    c.kill().unwrap();
    assert!(!c.wait().unwrap().success());
    let before = counts(&killed, "stages.jsonl", "stage");
    assert!(std::fs::read_to_string(killed.join("units.jsonl")).unwrap_or_default().lines().count() < 6);
    let mut again = shard(&killed, 0, 1);
    assert!(again.wait().unwrap().success());
    let after = counts(&killed, "stages.jsonl", "stage");
    assert!(before.keys().all(|s| after[s] == 1), "a finished stage was rebuilt: {before:?} -> {after:?}");
    assert!(after.values().all(|&n| n == 1), "{after:?}");
    assert_eq!(merge(&killed), expected, "resumed after a kill");
}

#[test]
fn shards_refuse_other_settings_and_unplanned_folders() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let run_unit = |extra: &[&str]| {
        let o = fpl(&[&["experiment", "run-unit", "--out", dir_arg(&out)], extra].concat()).output().unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = run_unit(&["--shard", "0/2"]);
    assert!(err.contains("no plan.json") && err.contains("fpl experiment plan"), "{err}");
    plan(&out);
    let err = run_unit(&["--shard", "0/2", "--seeds", "3", "--policy-steps", "40"]);
    assert!(err.contains("planned with other settings") && err.contains("seeds (saved 2, now 3)"), "{err}");
    assert!(!err.contains("policy_steps"), "a setting given as planned is not named: {err}");
    let err = run_unit(&["--shard", "2/2"]);
    assert!(err.contains("K must be in 0..N"), "{err}");
    let err = run_unit(&["--unit", "bimodal-square/seed-9/bc"]);
    assert!(err.contains("no unit bimodal-square/seed-9/bc"), "{err}");
    // Status: everything to do; a unit whose lock someone holds is running, by that holder.
    let status = || String::from_utf8(ok(fpl(&["experiment", "status", "--out", dir_arg(&out)])).stdout).unwrap();
    assert!(status().contains("6 units: 0 done, 0 running, 6 to do"), "{}", status());
    let lock = out.join("runs/bimodal-square/seed-1/fpl.lock");
    let held = fpl_core::eval::experiment::lock::try_acquire(&lock).unwrap().unwrap();
    let s = status();
    let line = s.lines().find(|l| l.starts_with("bimodal-square/seed-1/fpl ")).unwrap();
    assert!(
        line.contains(&format!("running  on {} {}", fpl_core::eval::experiment::lock::host(), std::process::id())),
        "{s}"
    );
    assert!(s.contains("6 units: 0 done, 1 running, 5 to do"), "{s}");
    drop(held);
    assert!(status().contains("0 running"));
    let err = fpl(&["experiment", "plan", "--out", dir_arg(&out), "--seeds", "3"]).output().unwrap();
    assert!(String::from_utf8_lossy(&err.stderr).contains("other settings"));
    // Nothing was computed; merge names what is missing and fails.
    let o = fpl(&["experiment", "merge", "--out", dir_arg(&out)]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("6 of the planned units have no result yet"), "{err}");
    assert!(err.contains("bimodal-square/seed-0/bc"), "{err}");
}

#[test]
fn a_failing_unit_does_not_stop_the_rest_of_its_shard() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    plan(&out);
    // Seed 0's labelled project has a damaged stamp: its FPL unit fails, naming the file, and
    // the folder is left as it is.
    let multi = out.join("work/bimodal-square/seed-0/multi");
    std::fs::create_dir_all(&multi).unwrap();
    std::fs::write(multi.join("experiment-stage.json"), "{ damaged").unwrap();
    let o = fpl(&["experiment", "run-unit", "--out", dir_arg(&out), "--shard", "0/1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("bimodal-square/seed-0/fpl: FAILED") && err.contains("experiment-stage.json"), "{err}");
    let status = String::from_utf8(ok(fpl(&["experiment", "status", "--out", dir_arg(&out)])).stdout).unwrap();
    assert!(status.contains("6 units: 5 done, 0 running, 1 to do"), "{status}");
    assert!(multi.join("experiment-stage.json").exists());
}
