//! Fuzzing the readers of the files a project is made of (episode files, the episode index, the
//! preference store, reward model folders, the embedding cache, the policy axes): mutated valid
//! files must give a `Result`, never a panic or a hang, and appending to a mutated store never
//! loses a record it could read. The folder targets mutate the weight files too. 2 000 cases per
//! target here; `scripts/fuzz.sh` runs 100 000.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::path::Path;

use fpl_core::data::{AxisLabel, PairRecord, PreferenceStore, Project, TaskKind, Verdict, decode_episode, parse_store};
use fpl_core::reward::{self, RewardOptions};
use fpl_tests::fuzz;
use serde_json::Value;

const CI_CASES: usize = 2000;

fn demo_bytes() -> Vec<u8> {
    let ep = fpl_core::sim::generate_demos(TaskKind::BimodalSquare, 1, 3, &|_| {}).unwrap().remove(0);
    fpl_core::data::encode_episode(&ep).unwrap()
}

#[test]
fn episode_files_never_panic_the_decoder() {
    let seed = fuzz::SafetensorsSeed::new(demo_bytes(), "fpl_episode");
    let path = Path::new("fuzzed.safetensors");
    let decode = |b: &[u8]| decode_episode(b, path).is_ok();
    fuzz::run("episode", fuzz::cases(CI_CASES), &mut |_, b| decode(b), &mut |m, keep| {
        let input = seed.mutate(m);
        keep("episode", input.clone());
        decode(&input)
    });
}

/// A project folder with three demo episodes.
fn small_project(dir: &Path) -> Project {
    let mut p = Project::create(dir, TaskKind::BimodalSquare).unwrap();
    p.add_episodes(&fpl_core::sim::generate_demos(TaskKind::BimodalSquare, 3, 5, &|_| {}).unwrap()).unwrap();
    p
}

#[test]
fn a_mutated_episode_index_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    small_project(dir.path());
    let index_path = dir.path().join("episodes").join("index.json");
    let index_bytes = std::fs::read(&index_path).unwrap();
    let index: Value = serde_json::from_slice(&index_bytes).unwrap();
    let open_all = |bytes: &[u8]| -> bool {
        std::fs::write(&index_path, bytes).unwrap();
        let Ok(p) = Project::open(dir.path()) else { return false };
        let ids: Vec<String> = p.episodes().iter().map(|m| m.id.clone()).collect();
        let loaded = ids.iter().all(|id| p.load_episode(id).is_ok());
        let seqs = fpl_core::reward::Sequences::load(&p, 4, None).is_ok();
        loaded && seqs
    };
    fuzz::run("index", fuzz::cases(CI_CASES), &mut |_, b| open_all(b), &mut |m, keep| {
        let input = m.json_text(&index);
        keep("index.json", input.clone());
        open_all(&input)
    });
    // Every file outside the index is as it was: opening and loading wrote nothing else.
    std::fs::write(&index_path, &index_bytes).unwrap();
    let p = Project::open(dir.path()).unwrap();
    assert_eq!(p.episodes().len(), 3);
    assert!(std::fs::read_dir(dir.path().join("episodes")).unwrap().count() == 4, "three episodes and the index");
}

fn pair(i: usize) -> PairRecord {
    PairRecord {
        id: String::new(),
        annotator: "fuzz".into(),
        a: format!("demo-{i:05}"),
        b: format!("demo-{:05}", i + 1),
        started_unix_ms: 1,
        ended_unix_ms: 2,
        labels: vec![
            AxisLabel { axis: "speed".into(), verdict: Verdict::A, seconds: 1.0, marks: Vec::new() },
            AxisLabel { axis: "right peg".into(), verdict: Verdict::Equal, seconds: 0.5, marks: Vec::new() },
        ],
        submission: format!("sub-{i}"),
        content: Vec::new(),
    }
}

#[test]
fn a_mutated_store_parses_and_an_append_keeps_every_readable_record() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("preferences.jsonl");
    let mut store = PreferenceStore::open(&path).unwrap();
    for i in 0..4 {
        store.append_pair(pair(i)).unwrap();
    }
    let first = store.active_pairs()[0].id.clone();
    store.retract(&first, "fuzz").unwrap();
    let seed = std::fs::read(&path).unwrap();
    let lines: Vec<Value> =
        seed.split(|&b| b == b'\n').filter(|l| !l.is_empty()).map(|l| serde_json::from_slice(l).unwrap()).collect();
    let check = |bytes: &[u8]| -> bool {
        let (entries, problems) = parse_store(bytes, 1, 0);
        let _ = fpl_core::data::active_pairs(&entries.iter().map(|(_, e)| e.clone()).collect::<Vec<_>>());
        std::fs::write(&path, bytes).unwrap();
        let _ = std::fs::remove_file(path.with_extension("jsonl.torn"));
        let Ok(mut store) = PreferenceStore::open(&path) else { return false };
        let before: Vec<String> = store.entries().iter().map(|e| e.id().to_owned()).collect();
        let added = store.append_pair(pair(99));
        let reopened = PreferenceStore::open(&path).unwrap();
        let after: std::collections::HashSet<&str> =
            reopened.entries().iter().map(fpl_core::data::StoreEntry::id).collect();
        for id in &before {
            assert!(after.contains(id.as_str()), "record {id} was lost by an append");
        }
        if let Ok(p) = &added {
            assert!(after.contains(p.id.as_str()), "the appended record {} is missing", p.id);
            let ids: Vec<&str> = reopened.entries().iter().map(fpl_core::data::StoreEntry::id).collect();
            assert_eq!(ids.iter().filter(|i| **i == p.id).count(), 1, "the new id {} is unique", p.id);
        }
        problems.is_empty()
    };
    fuzz::run("store", fuzz::cases(CI_CASES), &mut |_, b| check(b), &mut |m, keep| {
        let input = if m.below(2) == 0 {
            m.bytes(&seed)
        } else {
            let i = m.below(lines.len());
            let mut out = Vec::new();
            for (k, l) in lines.iter().enumerate() {
                out.extend(if k == i { m.json_text(l) } else { serde_json::to_vec(l).unwrap() });
                out.push(b'\n');
            }
            out
        };
        keep("preferences.jsonl", input.clone());
        check(&input)
    });
}

#[test]
fn a_mutated_reward_model_folder_is_refused_or_scores_without_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (project, cache) = fpl_tests::labelled_project(dir.path(), TaskKind::BimodalSquare, 6, 6, &[]).unwrap();
    let opts = RewardOptions { epochs: 1, stride: 16, ..RewardOptions::default() };
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
    let root = dir.path().to_path_buf();
    let files: Vec<std::path::PathBuf> =
        ["config.json", "stats.json", "scores.json", "model.safetensors", "curves.safetensors"]
            .iter()
            .map(|f| trained.dir.join(f))
            .chain([root.join("axes").join("policy_axes.json"), root.join("axes").join("embeddings.json")])
            .collect();
    let ids: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    let use_model = || -> bool {
        let Ok(project) = Project::open(&root) else { return false };
        let Ok(loaded) = reward::load(&project, None) else { return false };
        for id in &ids {
            let _ = loaded.standardized(id);
            let _ = reward::load_curves(&root, &loaded.name, id);
        }
        let Ok(cache) = fpl_core::axes::EmbeddingCache::load(&root) else { return false };
        let cfg = &loaded.model.config;
        let Ok(seqs) = reward::Sequences::load(&project, cfg.stride, Some((cfg.obs_mean.clone(), cfg.obs_std.clone())))
        else {
            return false;
        };
        let refs: Vec<&str> = ids.iter().map(String::as_str).collect();
        let by_axis = loaded.model.curves(&seqs, &refs, &reward::CondKey::Axis(0), cache.map()).is_ok();
        // A typed text reads its embedding from the (mutated) cache.
        let typed = cache.map().keys().min().cloned().unwrap_or_default();
        let by_text = loaded.model.curves(&seqs, &refs[..1], &reward::CondKey::Text(typed), cache.map()).is_ok();
        by_axis && by_text
    };
    fuzz::run_on_files("reward-folder", fuzz::cases(CI_CASES), &files, &mut || use_model());
    assert!(use_model(), "the restored model loads and scores");
}

#[test]
fn a_mutated_policy_folder_is_refused_or_acts_without_panic() {
    let dir = tempfile::tempdir().unwrap();
    let project = small_project(dir.path());
    let recipe = fpl_core::methods::bc_recipe(&project).unwrap();
    let mut opts = fpl_core::policy::PolicyOptions { width: 32, ctx_width: 16, n_blocks: 1, ..Default::default() };
    opts.train.steps = 2;
    opts.train.batch = 8;
    opts.train.warmup = 1;
    let trained = fpl_core::policy::train_on(&project, &recipe, &opts, &mut |_| true).unwrap();
    let files: Vec<std::path::PathBuf> =
        ["config.json", "training.json", "model.safetensors"].iter().map(|f| trained.dir.join(f)).collect();
    let ep = project.load_episode(&project.episodes()[0].id).unwrap();
    let act = || -> bool {
        let Ok(policy) = fpl_core::policy::folder::load(dir.path(), &trained.id) else { return false };
        let target = fpl_core::policy::Target::zero(policy.config.axes.len());
        let Ok(mut c) = fpl_core::eval::PolicyController::new(&policy, &target, 0) else { return false };
        (0..3).all(|t| c.act(ep.obs(t)).is_ok())
    };
    fuzz::run_on_files("policy-folder", fuzz::cases(CI_CASES), &files, &mut || act());
    assert!(act(), "the restored policy acts");
}
