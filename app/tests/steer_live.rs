//! The Steer view on a real project, policy and reward model: the live loop runs N steps on its
//! worker thread with the renderer off-screen and streams an .rrd that reads back; a slider moved
//! during a running episode reaches the policy within one chunk, the episode is added and the app
//! settles after the reopen; a policy of another task is refused. (The snapshot mid-episode is in
//! view_snapshots.rs.)
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable as _;
use fpl_app::steer::{Command, LiveSession, LiveState, load_setup};

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < Duration::from_secs(90), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn live_loop_runs_steps_renders_offscreen_and_streams_an_rrd_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let id = common::steer_project(dir.path());
    let setup = Arc::new(load_setup(dir.path(), &id).unwrap());
    assert!(setup.reward.is_some(), "{:?}", setup.notes);
    let axes = setup.axes().to_vec();
    assert!(!axes.is_empty());
    // The sliders start at the task's evaluation target, the one the experiment asks for: on
    // Bimodal Square every axis but the peg at the mean plus 2 standard deviations of its
    // training conditioning (not the upper decile).
    let project = fpl_core::data::Project::open(dir.path()).unwrap();
    let recipe = fpl_core::methods::recipe(&project, setup.policy.config.method).unwrap();
    let asked = fpl_core::eval::recipe_target(&recipe, setup.kind, fpl_core::methods::Ask::Best).unwrap();
    assert_eq!(setup.auto.values, asked.values);
    let plus_2_sd = |a: usize| {
        let col: Vec<f64> = recipe.cond.iter().flat_map(|c| c.per_step.iter().map(move |r| f64::from(r[a]))).collect();
        let mean = col.iter().sum::<f64>() / col.len() as f64;
        mean + 2.0 * (col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / col.len() as f64).sqrt()
    };
    assert!(
        (0..axes.len()).any(|a| (f64::from(setup.auto.values[a]) - plus_2_sd(a)).abs() < 1e-3),
        "no axis at mean + 2 sd: {:?} for {axes:?}",
        setup.auto.values
    );
    let session = LiveSession::start(Arc::clone(&setup), 3, setup.auto.values.clone(), None);
    session.send(Command::Rerun(true));
    session.send(Command::Speed(16.0));
    session.send(Command::Run);
    let n = 48;
    wait_for("48 steps", || session.snapshot().step >= n);
    session.send(Command::Pause);
    wait_for("the pause", || !session.snapshot().running);
    let s: LiveState = session.snapshot();
    assert!(s.error.is_none(), "{:?}", s.error);
    // A chunk of 8 actions is planned every 8 steps.
    let planned: Vec<usize> = s.planned.iter().map(|p| p.0).collect();
    assert_eq!(&planned[..6], &[0, 8, 16, 24, 32, 40], "{planned:?}");
    // Live reward curves: one per reward axis, a token every `stride` steps so far.
    let stride = setup.reward.as_ref().unwrap().model.config.stride;
    assert!(s.rewards.iter().all(|c| c.len() >= s.step / stride), "{:?}", s.rewards);
    // The live poses drive our renderer off-screen.
    let frame = fpl_app::render::frame_instances(&setup.scene, |b| fpl_app::steer::pose_of(&s.poses, b));
    let (device, queue) = fpl_app::render::headless_device().unwrap();
    let renderer = fpl_app::render::SceneRenderer::new(&device);
    let img = fpl_app::render::render_to_image(
        &device,
        &queue,
        &renderer,
        &frame,
        &fpl_app::render::OrbitCamera::default(),
        [160, 120],
    )
    .unwrap();
    let first = img.get_pixel(0, 0);
    assert!(img.pixels().any(|p| p != first), "the off-screen frame is blank");
    let rerun = s.rerun.clone().unwrap();
    session.stop();

    // No viewer listens here and `rerun` is not on PATH: the recording fell back to a file.
    let rec_dir = dir.path().join("recordings");
    let file = std::fs::read_dir(&rec_dir).unwrap().flatten().map(|e| e.path()).next().unwrap();
    assert!(rerun.contains(&file.display().to_string()), "{rerun}");
    let summary = fpl_core::record::read_rrd(&file).unwrap();
    let rows = &summary.rows_per_entity;
    let steps = s.step;
    assert_eq!(rows.get("/action/x"), Some(&steps), "{rows:?}");
    assert_eq!(rows.get("/gripper/command"), Some(&steps), "{rows:?}");
    assert_eq!(rows.get("/world/bodies/nut"), Some(&steps), "{rows:?}");
    for a in &axes {
        assert!(rows.get(&format!("/targets/{}", fpl_core::record::entity_name(a))).is_some(), "{rows:?}");
    }
    let reward_axes = &setup.reward.as_ref().unwrap().stats.axes;
    for a in reward_axes {
        let n = rows.get(&format!("/rewards/{}", fpl_core::record::entity_name(a))).copied().unwrap_or(0);
        assert_eq!(n, steps / stride, "{a}: {rows:?}");
    }
    assert_eq!(rows.get("/camera/image"), Some(&steps.div_ceil(8)), "one image per chunk: {rows:?}");
    assert!(summary.static_rows_per_entity.keys().any(|k| k.starts_with("/world/bodies/")), "{summary:?}");
}

#[test]
fn a_slider_moved_while_running_reaches_the_policy_within_one_chunk_and_the_episode_is_added() {
    let dir = tempfile::tempdir().unwrap();
    common::steer_project(dir.path());
    let mut h = common::workbench_with_project(dir.path());
    h.get_by_label("Steer").click();
    common::settle(&mut h);
    assert!(h.state().steer.setup().is_some(), "{:?}", h.state().steer.message);
    h.state_mut().steer.send(Command::Speed(4.0));
    h.get_by_label("Run").click();
    h.run_steps(2);
    let start = Instant::now();
    while h.state().steer.live.step < 12 {
        h.step();
        assert!(start.elapsed() < Duration::from_mins(1));
    }
    // Slider 0 is the speed; the target sliders follow, one per policy axis, then guidance and
    // temperature.
    let sliders: Vec<_> = h.get_all_by_role(egui::accesskit::Role::Slider).collect();
    let n_axes = h.state().steer.setup().unwrap().axes().len();
    assert_eq!(sliders.len(), 3 + n_axes);
    sliders[1].set_value_accesskit(-2.5);
    sliders[1 + n_axes].set_value_accesskit(3.0);
    h.run_steps(2);
    let asked = h.state().steer.sliders.clone();
    assert!((asked[0] + 2.5).abs() < 1e-6, "{asked:?}");
    let start = Instant::now();
    loop {
        h.step();
        let live = &h.state().steer.live;
        if let Some((changed_at, _)) = live.targets.iter().rev().find(|(_, t)| t == &asked)
            && let Some((planned_at, used)) = live.planned.iter().find(|(s, _)| s >= changed_at)
        {
            assert_eq!(used, &asked, "the next chunk after the change uses the new target");
            assert!(planned_at - changed_at <= 8, "changed at {changed_at}, planned at {planned_at}");
            break;
        }
        assert!(start.elapsed() < Duration::from_mins(1), "the new target never reached the policy");
    }
    // The guidance slider reached the worker too (it applies from the next chunk).
    let start = Instant::now();
    while !h.state().steer.live.sampling.iter().any(|(_, s)| (s.guidance - 3.0).abs() < 1e-6) {
        h.step();
        assert!(start.elapsed() < Duration::from_mins(1), "the guidance never reached the worker");
    }
    // Run to the end, then add the episode to the project as a rollout with its targets.
    h.state_mut().steer.send(Command::Speed(64.0));
    let start = Instant::now();
    while h.state().steer.live.episode.is_none() {
        h.step();
        std::thread::sleep(Duration::from_millis(5));
        assert!(start.elapsed() < Duration::from_mins(2), "the episode did not end");
    }
    h.run_steps(2);
    h.get_by_label("Add to project").click();
    let start = Instant::now();
    while h.state().workspace.as_ref().unwrap().project.episodes().iter().all(|m| !m.id.starts_with("steer-")) {
        h.step();
        std::thread::sleep(Duration::from_millis(5));
        let st = h.state();
        assert!(
            start.elapsed() < Duration::from_mins(1),
            "the rollout was not added: {:?} / jobs busy {} / steer loading {}",
            st.steer.message,
            st.jobs.busy(),
            st.steer.is_loading()
        );
    }
    // The add reopens the project: the app settles again although the Annotate view (not shown)
    // has not taken the pair it read (it used to count as busy until the view was shown).
    common::settle(&mut h);
    assert!(h.state().steer.setup().is_some(), "{:?}", h.state().steer.message);
    let ws = h.state().workspace.as_ref().unwrap();
    let added = ws.project.episodes().iter().find(|m| m.id.starts_with("steer-")).unwrap();
    assert_eq!(added.source, fpl_core::data::Source::Rollout);
    assert!(added.targets.is_some());
    assert!(added.expert.as_ref().unwrap()["target_changes"].is_array());
}

#[test]
fn a_corrupt_preset_file_is_named_and_no_policy_offers_training() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 2);
    std::fs::write(dir.path().join("steer_presets.json"), "{ not json").unwrap();
    let mut h = common::workbench_with_project(dir.path());
    h.get_by_label("Steer").click();
    h.run_steps(2);
    let msg = h.state().steer.message.clone().unwrap_or_default();
    assert!(msg.contains("steer_presets.json"), "{msg}");
    h.get_by_label("Train a policy...").click();
    h.run_steps(2);
    assert_eq!(h.state().view, fpl_app::views::View::Train);
}

/// Copies the files of policy `id` from the project in `from` into the project in `to`.
fn copy_policy(from: &Path, to: &Path, id: &str) {
    let (src, dst) = (fpl_core::policy::policy_dir(from, id), fpl_core::policy::policy_dir(to, id));
    std::fs::create_dir_all(&dst).unwrap();
    for e in std::fs::read_dir(&src).unwrap().flatten() {
        assert!(e.path().is_file(), "{}", e.path().display());
        std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
    }
}

#[test]
fn a_policy_of_another_task_is_refused_with_what_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let square = dir.path().join("square");
    let project = common::small_project(&square, 3);
    let mut opts = fpl_core::policy::PolicyOptions { width: 32, ctx_width: 16, n_blocks: 1, ..Default::default() };
    opts.train.steps = 2;
    opts.train.batch = 8;
    opts.train.warmup = 1;
    let recipe = fpl_core::methods::recipe(&project, fpl_core::methods::Method::Oracle).unwrap();
    let id = fpl_core::policy::train_on(&project, &recipe, &opts, &mut |_| true).unwrap().id;
    load_setup(&square, &id).unwrap();
    // The same policy in an Object Rearrangement project.
    let other = dir.path().join("rearrangement");
    let mut project = fpl_core::data::Project::create(&other, fpl_core::data::TaskKind::ObjectRearrangement).unwrap();
    let task = fpl_core::sim::make_task(fpl_core::data::TaskKind::ObjectRearrangement).unwrap();
    project.add_episodes(&fpl_core::sim::generate_demos(project.task(), 1, 3, &|_| {}).unwrap()).unwrap();
    project.save_scene(&task.scene()).unwrap();
    copy_policy(&square, &other, &id);
    let Err(err) = load_setup(&other, &id) else { panic!("a Bimodal Square policy was accepted") };
    assert!(err.contains("does not fit this project"), "{err}");
    assert!(err.contains(&fpl_core::policy::policy_dir(&other, &id).display().to_string()), "{err}");
    assert!(err.contains(&format!("{}-D observations", task.obs_dim())), "{err}");
    // The view says so instead of starting an episode.
    let mut h = common::workbench_with_project(&other);
    h.get_by_label("Steer").click();
    common::settle(&mut h);
    let steer = &h.state().steer;
    assert!(steer.setup().is_none());
    assert!(steer.message.as_deref().is_some_and(|m| m.contains("does not fit")), "{:?}", steer.message);
    assert!(h.query_by_label("Run").is_none());
}

/// Guidance changes the chunks the policy samples: two episodes from one seed and one target,
/// one at the policy's saved guidance and one at 4, part after their first step; at the saved
/// values sent as a command they do not (a control that did nothing would pass neither).
#[test]
#[allow(clippy::float_cmp, reason = "the same seed must give bit-identical actions")]
fn the_guidance_control_changes_the_sampled_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let id = common::steer_project(dir.path());
    let setup = Arc::new(load_setup(dir.path(), &id).unwrap());
    let saved = setup.policy.sampling();
    let first_action = |sampling: Option<fpl_core::policy::Sampling>| {
        let session = LiveSession::start(Arc::clone(&setup), 5, setup.auto.values.clone(), None);
        if let Some(s) = sampling {
            session.send(Command::Sampling(s));
        }
        session.send(Command::Step);
        wait_for("one step", || session.snapshot().step >= 1);
        let live = session.snapshot();
        session.stop();
        assert!(live.error.is_none(), "{:?}", live.error);
        (live.action.unwrap(), live.sampling)
    };
    let (plain, log) = first_action(None);
    assert_eq!(log, vec![(0, saved)], "the episode starts at the policy's saved values");
    let (same, _) = first_action(Some(saved));
    assert_eq!(plain, same, "the saved values sent again change nothing");
    let strong = fpl_core::policy::Sampling { guidance: 4.0, ..saved };
    let (guided, log) = first_action(Some(strong));
    assert_eq!(log.last(), Some(&(0, strong)));
    assert_ne!(plain, guided, "guidance 4 left the first chunk as it was");
}
