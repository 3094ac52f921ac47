//! Episodes on disk: safetensors round trip, the project folder, and bad input.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Episode, EpisodeMeta, Outcome, Peg, Project, Source, TaskKind, decode_episode, encode_episode};

fn tiny_episode(id: &str) -> Episode {
    let (len, d, a, b) = (3, 2, 4, 2);
    Episode {
        meta: EpisodeMeta {
            seed: 9,
            len,
            obs_dim: d,
            action_dim: a,
            n_bodies: b,
            outcome: Outcome::Square { peg: Peg::None },
            mode: "left".into(),
            ..EpisodeMeta::new(id.into(), TaskKind::BimodalSquare, Source::Demo)
        },
        observations: (0..(len + 1) * d).map(|i| i as f32 * 0.5).collect(),
        actions: (0..len * a).map(|i| -(i as f32)).collect(),
        poses: (0..(len + 1) * b * 7).map(|i| i as f32).collect(),
    }
}

#[test]
fn episode_round_trips_through_safetensors() {
    let ep = tiny_episode("demo-00001");
    let bytes = encode_episode(&ep).unwrap();
    let back = decode_episode(&bytes, std::path::Path::new("x.safetensors")).unwrap();
    assert_eq!(back, ep);
}

#[test]
fn project_stores_and_reopens_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = Project::create(dir.path(), TaskKind::BimodalSquareInverted).unwrap();
    assert_eq!(p.task(), TaskKind::BimodalSquare, "the inverted square shares the square's data");
    p.add_episodes(&[tiny_episode("demo-00000"), tiny_episode("demo-00001")]).unwrap();
    let p = Project::open(dir.path()).unwrap();
    assert_eq!(p.episodes().len(), 2);
    let mut stored = tiny_episode("demo-00001");
    stored.meta.content_hash = stored.content_hash();
    assert_eq!(p.load_episode("demo-00001").unwrap(), stored, "as added, with its content hash");
    let mut moved = tiny_episode("demo-00001");
    moved.observations[3] += 1e-3;
    assert_ne!(moved.content_hash(), stored.meta.content_hash, "any change to the arrays changes the hash");
    assert!(p.load_episode("demo-00009").is_err());
}

#[test]
fn bad_projects_and_files_are_named_in_errors() {
    let dir = tempfile::tempdir().unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("not an FPL project"), "{err}");

    let mut p = Project::create(dir.path(), TaskKind::ObjectRearrangement).unwrap();
    let err = Project::open_or_create(dir.path(), TaskKind::BimodalSquare).unwrap_err().to_string();
    assert!(err.contains("fpl.toml") && err.contains("object-rearrangement"), "{err}");
    let err = p.add_episodes(&[tiny_episode("demo-00000")]).unwrap_err().to_string();
    assert!(err.contains("bimodal-square"), "{err}");

    let path = dir.path().join("broken.safetensors");
    let err = decode_episode(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json", &path).unwrap_err().to_string();
    assert!(err.contains("broken.safetensors"), "{err}");

    std::fs::write(dir.path().join("fpl.toml"), "schema_version = 99\ntask = \"bimodal-square\"\ncreated_by = \"x\"\n")
        .unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("newer"), "{err}");
}

/// A project holding `demo-00000`, its index file and that file's text.
fn indexed_project(dir: &std::path::Path) -> (Project, std::path::PathBuf, String) {
    let mut p = Project::create(dir, TaskKind::BimodalSquare).unwrap();
    p.add_episodes(&[tiny_episode("demo-00000")]).unwrap();
    let index = dir.join("episodes").join("index.json");
    let text = std::fs::read_to_string(&index).unwrap();
    (p, index, text)
}

#[test]
fn ids_read_from_the_index_cannot_reach_outside_the_project() {
    let dir = tempfile::tempdir().unwrap();
    let (mut p, index, text) = indexed_project(dir.path());
    let err = p.add_episodes(&[tiny_episode("../outside")]).unwrap_err().to_string();
    assert!(err.contains("episode") && err.contains(".."), "{err}");
    for bad in ["../../outside", "/tmp/abs", "a/b"] {
        std::fs::write(&index, text.replace("demo-00000", bad)).unwrap();
        let err = Project::open(dir.path()).unwrap_err().to_string();
        assert!(err.contains("index.json") && err.contains("episode 0"), "{bad}: {err}");
    }
    let mut twice: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    twice.push(twice[0].clone());
    std::fs::write(&index, serde_json::to_string(&twice).unwrap()).unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("appears twice"), "{err}");
}

#[test]
fn an_index_that_disagrees_with_the_episode_file_is_an_error_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let (_, index, text) = indexed_project(dir.path());
    std::fs::write(&index, text.replace("\"len\":3", "\"len\":2")).unwrap();
    let p = Project::open(dir.path()).unwrap();
    let err = p.load_episode("demo-00000").unwrap_err().to_string();
    assert!(
        err.contains("demo-00000.safetensors") && err.contains("index.json") && err.contains("of 2 steps"),
        "{err}"
    );
}

#[test]
fn a_length_of_1e12_is_refused_before_any_allocation() {
    let mut ep = tiny_episode("demo-00000");
    for (len, obs) in [(1_000_000_000_000, 2), (usize::MAX, 2), (3, usize::MAX), (3, 1 << 40)] {
        ep.meta.len = len;
        ep.meta.obs_dim = obs;
        let err = ep.meta.check_dims().unwrap_err();
        assert!(err.contains("over the limit"), "{err}");
        assert!(encode_episode(&ep).is_err());
    }
    let dir = tempfile::tempdir().unwrap();
    let (_, index, text) = indexed_project(dir.path());
    std::fs::write(&index, text.replace("\"len\":3", "\"len\":1000000000000")).unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("index.json") && err.contains("over the limit"), "{err}");
}

#[test]
fn pair_ids_are_checked_before_an_export_writes_anything() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("export");
    let good = fpl_core::data::PairRecord {
        id: "p-000001".into(),
        annotator: "a".into(),
        a: "demo-00000".into(),
        b: "demo-00001".into(),
        started_unix_ms: 0,
        ended_unix_ms: 0,
        labels: vec![],
        submission: String::new(),
        content: Vec::new(),
    };
    let bad = fpl_core::data::PairRecord { id: "../../escaped".into(), ..good.clone() };
    let err = fpl_core::data::export_fpl_layout(&[&good, &bad], &out).unwrap_err().to_string();
    assert!(err.contains("escaped"), "{err}");
    assert!(!out.exists() && !dir.path().join("escaped").exists(), "nothing was written");
}

#[test]
fn model_and_policy_names_cannot_leave_their_folders() {
    let dir = tempfile::tempdir().unwrap();
    let p = Project::create(dir.path(), TaskKind::BimodalSquare).unwrap();
    std::fs::create_dir_all(dir.path().join("models")).unwrap();
    std::fs::write(dir.path().join("models").join("current_reward.txt"), "../../elsewhere").unwrap();
    let err = fpl_core::reward::load(&p, None).err().unwrap().to_string();
    assert!(err.contains("current_reward.txt") && err.contains("elsewhere"), "{err}");
    let err = fpl_core::reward::load(&p, Some("../x")).err().unwrap().to_string();
    assert!(err.contains("reward model name"), "{err}");
    let err = fpl_core::policy::folder::load(dir.path(), "../../p").err().unwrap().to_string();
    assert!(err.contains("policy id"), "{err}");
}
