//! Episodes on disk: safetensors round trip, the project folder, and bad input.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Episode, EpisodeMeta, Outcome, Peg, Project, Source, TaskKind, decode_episode, encode_episode};

fn tiny_episode(id: &str) -> Episode {
    let (len, d, a, b) = (3, 2, 4, 2);
    Episode {
        meta: EpisodeMeta {
            id: id.into(),
            task: TaskKind::BimodalSquare,
            source: Source::Demo,
            seed: 9,
            len,
            obs_dim: d,
            action_dim: a,
            n_bodies: b,
            success: false,
            outcome: Outcome::Square { peg: Peg::None },
            first_success_step: None,
            events: vec![],
            policy_id: None,
            iteration: None,
            targets: None,
            expert: None,
            mode: "left".into(),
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
    assert_eq!(p.load_episode("demo-00001").unwrap(), tiny_episode("demo-00001"));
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
