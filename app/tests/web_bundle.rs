//! The web build's project bundle (`fpl export-web`) and in-memory store, tested natively: the
//! bundle carries the project whole, bad bundles are refused with a sentence, and what the store
//! records is the JSONL that `fpl prefs import` merges.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::cell::RefCell;
use std::rc::Rc;

use fpl_app::bundle::{BUNDLE_SCHEMA, export_bundle, parse_bundle};
use fpl_core::data::{AxisLabel, PairRecord, Project, StoreEntry, Verdict, store_line};

fn pair(a: &str, b: &str) -> PairRecord {
    PairRecord {
        id: String::new(),
        annotator: "human:web".into(),
        a: a.into(),
        b: b.into(),
        started_unix_ms: 1_700_000_000_000,
        ended_unix_ms: 1_700_000_004_000,
        labels: vec![AxisLabel { axis: "speed".into(), verdict: Verdict::A, seconds: 2.5, marks: Vec::new() }],
        submission: String::new(),
        content: Vec::new(),
    }
}

#[test]
fn a_bundle_carries_the_project_and_its_curves_and_the_download_imports() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("proj");
    common::labelled_project(&dir, true);
    let project = Project::open(&dir).unwrap();

    let out = fpl_app::cli::export_web::run(&dir, None, false).unwrap();
    assert!(out.contains("proj.fplweb"), "{out}");
    let bytes = std::fs::read(dir.join("proj.fplweb")).unwrap();
    assert_eq!(bytes, export_bundle(&dir, false).unwrap(), "the export is deterministic");
    let bundle = parse_bundle(&bytes).unwrap();
    let m = bundle.manifest.clone();
    assert_eq!(m.schema_version, BUNDLE_SCHEMA);
    assert_eq!(m.episodes, project.episodes());
    assert_eq!(bundle.episodes.len(), project.episodes().len());
    for meta in project.episodes() {
        assert_eq!(bundle.episodes[&meta.id], project.load_episode(&meta.id).unwrap(), "{}", meta.id);
    }
    let model = m.model.as_ref().unwrap();
    let curves = fpl_app::inspect::load_model(&project, None).unwrap().curves;
    assert_eq!(bundle.curves, curves);
    assert_eq!(bundle.curves.len(), project.episodes().len());
    assert!(!model.stats.axes.is_empty());
    assert_eq!(fpl_core::data::active_pairs(&m.prefs).len(), 12);

    // The store in memory: the project's 12 pairs plus what is annotated here; the hook sees
    // only the added entries.
    let seen: Rc<RefCell<Vec<StoreEntry>>> = Rc::default();
    let hook = {
        let seen = Rc::clone(&seen);
        Box::new(move |e: &[StoreEntry]| *seen.borrow_mut() = e.to_vec())
    };
    let (ids, root) = (project.episodes().iter().map(|m| m.id.clone()).collect::<Vec<_>>(), bundle.root());
    let theirs = fpl_core::data::active_pairs(&m.prefs)[0].annotator.clone();
    let (mut ws, model) = bundle.into_workspace(Vec::new(), hook).unwrap();
    assert_eq!(ws.root(), root);
    assert_eq!(model.unwrap().axes(), m.model.as_ref().unwrap().stats.axes);
    assert_eq!(ws.active_pairs.len(), 12);
    assert_eq!(ws.episodes.load(&ids[0]).unwrap(), project.load_episode(&ids[0]).unwrap());
    ws.store.append(pair(&ids[0], &ids[1])).unwrap();
    ws.store.append(pair(&ids[2], &ids[3])).unwrap();
    ws.store.retract_last("human:web").unwrap();
    // Only pairs added here can be undone; the project's are someone else's.
    ws.store.retract_last(&theirs).unwrap();
    let replies = ws.store.poll();
    assert_eq!(replies.len(), 4);
    assert_eq!(replies.last().unwrap().active.len(), 13);
    assert_eq!(seen.borrow().len(), 3, "two pairs and one undo");
    assert_eq!(ws.store.added_entries(), seen.borrow().as_slice());

    // The download: store JSONL; `fpl prefs import` takes the pair that was not undone.
    let jsonl: String = seen.borrow().iter().map(|e| store_line(e).unwrap() + "\n").collect();
    let file = tmp.path().join("prefs.jsonl");
    std::fs::write(&file, jsonl).unwrap();
    let out = fpl_app::cli::prefs::import(&dir, &file).unwrap();
    assert!(out.contains("imported 1 pairs"), "{out}");
    let out = fpl_app::cli::prefs::import(&dir, &file).unwrap();
    assert!(out.contains("imported 0 pairs") && out.contains("1 already present"), "{out}");
}

#[test]
fn a_file_that_is_not_a_bundle_or_is_newer_is_refused_with_a_sentence() {
    let e = parse_bundle(b"hello").err().unwrap();
    assert!(e.starts_with("not an FPL project bundle"), "{e}");
    // An episode file is safetensors too, but not a bundle.
    let tmp = tempfile::tempdir().unwrap();
    let project = common::small_project(tmp.path(), 1);
    let episode = std::fs::read(tmp.path().join("episodes").join(format!("{}.safetensors", project.episodes()[0].id)));
    let e = parse_bundle(&episode.unwrap()).err().unwrap();
    assert!(e.contains("no 'fpl_web_bundle' manifest"), "{e}");

    let manifest = serde_json::json!({ "format": "fpl-web-bundle", "schema_version": 99 }).to_string();
    let header = serde_json::json!({ "__metadata__": { "fpl_web_bundle": manifest } }).to_string();
    let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(header.as_bytes());
    let e = parse_bundle(&bytes).err().unwrap();
    assert!(e.contains("schema version 99, newer than this page understands (1)"), "{e}");
}
