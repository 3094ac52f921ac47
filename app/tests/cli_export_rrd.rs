//! `fpl export-rrd` end to end on a small labelled project with a reward model: one episode and
//! every episode written to `.rrd` files and read back with Rerun's decoder (entity paths and row
//! counts of the bodies' transforms, the action, the targets and the per-axis reward scalars), and
//! the errors for a missing episode or a wrong choice of episodes.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::collections::BTreeMap;

use fpl_app::cli::export_rrd;
use fpl_core::data::Project;
use fpl_core::record::{Recorder, RrdSummary, entity_name, read_rrd};

/// Rows per entity of the episode's events, bodies, action and reward axes, under `prefix`.
fn assert_episode_rows(
    s: &RrdSummary,
    prefix: &str,
    meta: &fpl_core::data::EpisodeMeta,
    bodies: &[String],
    rewards: Option<(&[String], usize)>,
) {
    let (rows, len) = (&s.rows_per_entity, meta.len);
    assert_eq!(rows.get(&format!("{prefix}/events")).copied().unwrap_or(0), meta.events.len(), "{rows:?}");
    for name in ["action/x", "action/y", "action/z", "gripper/command"] {
        assert_eq!(rows.get(&format!("{prefix}/{name}")), Some(&len), "{name}: {rows:?}");
    }
    // Body 0 is the world: it never moves and is not logged per step.
    for body in bodies {
        assert_eq!(rows.get(&format!("{prefix}{body}")), Some(&(len + 1)), "{body}: {rows:?}");
    }
    match rewards {
        Some((axes, tokens)) => {
            for a in axes {
                assert_eq!(rows.get(&format!("{prefix}/rewards/{}", entity_name(a))), Some(&tokens), "{a}: {rows:?}");
            }
        }
        None => assert_eq!(s.rows_under(&format!("{prefix}/rewards/")), 0, "{rows:?}"),
    }
}

#[test]
fn export_rrd_writes_one_episode_or_all_with_reward_curves_that_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("proj");
    common::labelled_project(&root, true);
    let model = fpl_core::reward::current_model(&root).unwrap();
    let cfg: fpl_core::reward::RewardConfig =
        fpl_core::data::read_json(&fpl_core::reward::model_dir(&root, &model).join("config.json"), "config").unwrap();
    let mut project = Project::open(&root).unwrap();
    let scene = project.scene().unwrap();
    let bodies: Vec<String> = (1..scene.bodies.len()).map(|b| format!("/{}", Recorder::body_path(&scene, b))).collect();
    assert!(!bodies.is_empty());

    // A rollout with its targets and one change of target (as the Steer view records them); the
    // reward model has not scored it, so it has no curves.
    let mut rollout = project.load_episode(&project.episodes()[0].id).unwrap();
    rollout.meta.id = "steer-test-s0".into();
    rollout.meta.source = fpl_core::data::Source::Rollout;
    rollout.meta.targets = Some(BTreeMap::from([("speed".to_owned(), 1.0), ("right peg".to_owned(), -0.5)]));
    rollout.meta.expert = Some(serde_json::json!({ "target_changes": [
        { "step": 20, "targets": { "speed": -2.0, "right peg": -0.5 } }
    ]}));
    project.add_episodes(std::slice::from_ref(&rollout)).unwrap();
    let project = Project::open(&root).unwrap();
    let metas = project.episodes().to_vec();
    assert_eq!(metas.len(), 11);

    // One demo: bodies, action and the model's reward scalars, one per token.
    let demo = &metas[3];
    let out = export_rrd::run(&root, Some(&demo.id), false, None).unwrap();
    let file = root.join("recordings").join(format!("{}.rrd", demo.id));
    assert!(out.contains(&file.display().to_string()) && out.contains("1 with reward curves"), "{out}");
    let s = read_rrd(&file).unwrap();
    let tokens = fpl_app::inspect::token_steps(demo.len, cfg.stride).len();
    assert_episode_rows(&s, "", demo, &bodies, Some((&cfg.axes, tokens)));
    assert_eq!(s.rows_under("/targets/"), 0, "a demo has no targets: {:?}", s.rows_per_entity);
    assert!(s.static_rows_per_entity.keys().any(|k| k.starts_with(&format!("{}/", bodies[0]))), "{s:?}");

    // Every episode into one file, each under `episodes/<id>`; the rollout's targets per change.
    let all = dir.path().join("all.rrd");
    let out = export_rrd::run(&root, None, true, Some(&all)).unwrap();
    assert!(out.contains("wrote 11 episodes (10 with reward curves"), "{out}");
    let s = read_rrd(&all).unwrap();
    for m in &metas {
        let prefix = format!("/episodes/{}", entity_name(&m.id));
        let tokens = fpl_app::inspect::token_steps(m.len, cfg.stride).len();
        let rewards = (m.source != fpl_core::data::Source::Rollout).then_some((cfg.axes.as_slice(), tokens));
        assert_episode_rows(&s, &prefix, m, &bodies, rewards);
    }
    let prefix = "/episodes/steer-test-s0/targets";
    assert_eq!(s.rows_per_entity.get(&format!("{prefix}/speed")), Some(&2), "{:?}", s.rows_per_entity);
    assert_eq!(s.rows_per_entity.get(&format!("{prefix}/right_peg")), Some(&2), "{:?}", s.rows_per_entity);

    // Bad choices name what to give.
    let err = format!("{:#}", export_rrd::run(&root, Some("demo-99999"), false, None).unwrap_err());
    assert!(err.contains("no episode 'demo-99999'"), "{err}");
    let err = format!("{:#}", export_rrd::run(&root, None, false, None).unwrap_err());
    assert!(err.contains("--episode ID or --all"), "{err}");
    let err = format!("{:#}", export_rrd::run(&root, Some(&demo.id), true, None).unwrap_err());
    assert!(err.contains("--episode ID or --all"), "{err}");
}
