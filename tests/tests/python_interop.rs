//! Against the real Python tools scripts/setup.sh installs in .cache/py.
//!
//! MuJoCo's own bindings load and step every scene under assets/ as it is (MJCF `<include>`, no
//! text splicing), so MuJoCo's viewer opens them.
//!
//! `fpl import` of datasets written by the real writers (h5py for robomimic's HDF5 layout,
//! pyarrow and the ffmpeg CLI for LeRobot's v3.0 and v2.1 layouts: tests/fixtures/write_datasets.py,
//! run with the Python environment scripts/setup.sh makes in .cache/py). The LeRobot fixtures
//! follow LeRobot's documented layout; the `lerobot` package itself is not used (its last release
//! for this machine's Python 3.11 pulls torch, torchvision and torchcodec, gigabytes in all).
//! What the writer wrote is what the project holds; bad files are refused with the file and the
//! reason and nothing is written; a reward model and a policy train on imported state; labels go
//! back out as a parquet table pyarrow reads.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use fpl_core::data::{AxisLabel, PairRecord, PreferenceStore, Project, Source, TaskKind, Verdict};
use fpl_core::dataset::{self, DatasetInfo, Format, ImportOptions};
use serde_json::Value;

fn python() -> PathBuf {
    let py = fpl_core::paths::cache_dir().join("py").join("bin").join("python");
    assert!(
        py.is_file(),
        "{} is missing: run scripts/setup.sh (it makes the fixtures' Python environment)",
        py.display()
    );
    py
}

/// The fixtures, written once per test run into target/ (never into the git tree).
fn fixtures() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dataset-fixtures");
        let _ = std::fs::remove_dir_all(&dir);
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join("write_datasets.py");
        let out = Command::new(python()).arg(&script).arg(&dir).output().unwrap();
        assert!(out.status.success(), "{}: {}", script.display(), String::from_utf8_lossy(&out.stderr));
        dir
    })
}

fn expected() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("expected.json")).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

fn assert_close(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: {got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() <= 1e-6 * w.abs().max(1.0), "{what}: {got:?} vs {want:?}");
    }
}

/// Every episode's length and first and last observation and action against `want`.
fn check_episodes(project: &Project, want: &[Value], id: impl Fn(u64) -> String, obs: &str) {
    assert_eq!(project.episodes().len(), want.len());
    for w in want {
        let index = w["index"].as_u64().unwrap();
        let ep = project.load_episode(&id(index)).unwrap();
        let len = ep.meta.len;
        assert_eq!(len as u64, w["len"].as_u64().unwrap(), "{}", ep.meta.id);
        assert_eq!(ep.meta.source, Source::Imported);
        assert_eq!(ep.meta.origin.as_ref().unwrap().episode_index, index);
        assert_close(ep.obs(0), &floats(&w[format!("first_{obs}")]), "first observation");
        assert_close(ep.obs(len), &floats(&w[format!("last_{obs}")]), "last observation");
        assert_close(ep.action(0), &floats(&w["first_action"]), "first action");
        assert_close(ep.action(len - 1), &floats(&w["last_action"]), "last action");
    }
}

#[test]
fn robomimic_import_holds_what_h5py_wrote_and_reads_camera_frames() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("p");
    let report =
        dataset::import(Format::Robomimic, &fixtures().join("robomimic.hdf5"), &root, &ImportOptions::default())
            .unwrap();
    assert_eq!((report.episodes, report.obs_dim, report.action_dim), (16, 7, 7), "{report}");
    let project = Project::open(&root).unwrap();
    assert_eq!(project.task(), TaskKind::Dataset);
    let want = expected();
    let demos = want["robomimic"].as_array().unwrap();
    check_episodes(&project, demos, |i| format!("demo_{i}"), "obs");
    // The recorded key order, the environment and the rate.
    let info = DatasetInfo::read(&root).unwrap().unwrap();
    let keys: Vec<_> = info.obs_keys.iter().map(|k| (k.name.as_str(), k.dim)).collect();
    assert_eq!(keys, [("object", 4), ("robot0_eef_pos", 3)]);
    assert_eq!(info.env_args.as_ref().unwrap()["env_name"], "Lift");
    assert_eq!(project.episodes()[0].origin.as_ref().unwrap().tasks, ["Lift"], "the environment's name as the task");
    assert!((info.fps - 20.0).abs() < 1e-6 && !info.last_obs_repeated);
    // robomimic's sparse reward: the first rewarded step is the first success.
    let m = &project.episodes()[0];
    assert_eq!(m.first_success_step, Some(m.len - 5));
    // Camera frames come from the file on demand, exactly as written (raw uint8, no codec).
    let origin = m.origin.as_ref().unwrap();
    let cam = &origin.cameras[0];
    assert_eq!((cam.name.as_str(), cam.width, cam.height), ("agentview_image", 84, 84));
    let frame = dataset::frames::read_frame(origin, cam, m.len, 3).unwrap();
    assert_eq!((frame.width, frame.height, frame.rgb.len()), (84, 84, 84 * 84 * 3));
    let px = |x: usize, y: usize| &frame.rgb[(y * 84 + x) * 3..(y * 84 + x) * 3 + 3];
    assert_eq!(px(10, 40), [demos[0]["frame_3_red"].as_u64().unwrap() as u8, 30, 0]);
    // The second camera (the picker's other choice), of its own size; the final observation
    // shows the last frame.
    assert_eq!(info.cameras, ["agentview_image", "robot0_eye_in_hand_image"]);
    let hand = &origin.cameras[1];
    let f = dataset::frames::read_frame(origin, hand, m.len, m.len).unwrap();
    assert_eq!((f.width, f.height), (32, 32));
    assert_eq!(&f.rgb[..3], [0, ((m.len - 1) * 2) as u8, 0]);
    // Asked-for keys, in the asked order.
    let root2 = dir.path().join("q");
    let only = ImportOptions {
        obs_keys: Some(vec!["robot0_eef_pos".into()]),
        cameras: Some(vec!["robot0_eye_in_hand_image".into()]),
    };
    let r2 = dataset::import(Format::Robomimic, &fixtures().join("robomimic.hdf5"), &root2, &only).unwrap();
    assert_eq!((r2.obs_dim, r2.cameras.as_slice()), (3, ["robot0_eye_in_hand_image".to_owned()].as_slice()));
}

#[test]
fn lerobot_v30_and_v21_imports_hold_what_pyarrow_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let want = expected();
    for (name, dim) in [("lerobot_v30", 6), ("lerobot_v21", 4)] {
        let root = dir.path().join(name);
        let report =
            dataset::import(Format::Lerobot, &fixtures().join(name), &root, &ImportOptions::default()).unwrap();
        assert_eq!((report.episodes, report.obs_dim, report.action_dim), (3, dim, dim), "{report}");
        let project = Project::open(&root).unwrap();
        check_episodes(&project, want[name].as_array().unwrap(), |i| format!("episode_{i:06}"), "state");
        let info = DatasetInfo::read(&root).unwrap().unwrap();
        assert!(info.last_obs_repeated && (info.fps - 10.0).abs() < 1e-6);
        assert_eq!(info.codebase_version.as_deref(), Some(if name == "lerobot_v30" { "v3.0" } else { "v2.1" }));
        // The task's words and the robot, kept in dataset.json and with each episode in index.json.
        assert_eq!(info.robot_type.as_deref(), Some("so100"));
        for m in project.episodes() {
            assert_eq!(m.origin.as_ref().unwrap().tasks, ["lift the cube"], "{name} {}", m.id);
        }
        if name == "lerobot_v30" {
            assert_eq!(info.cameras, ["observation.images.front"]);
            check_video_frames(&project);
        }
    }
}

/// A LeRobot dataset recorded with `use_videos=False`: its `image` feature becomes a camera whose
/// frames are the PNGs in the data file (exact pixels), and a feature that is neither state,
/// action nor camera is named in the report as not imported (it was imported with no camera and
/// no word).
#[test]
fn lerobot_image_features_become_cameras_and_the_rest_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("p");
    let report =
        dataset::import(Format::Lerobot, &fixtures().join("lerobot_v30_images"), &root, &ImportOptions::default())
            .unwrap();
    assert_eq!(report.cameras, ["observation.images.wrist"], "{report}");
    assert_eq!(report.not_imported, ["observation.effort"], "{report}");
    assert!(report.to_string().contains("not imported: observation.effort"), "{report}");
    let project = Project::open(&root).unwrap();
    for (e, m) in project.episodes().iter().enumerate() {
        let origin = m.origin.as_ref().unwrap();
        assert_eq!(origin.tasks, ["put the cube in the bowl"]);
        let camera = &origin.cameras[0];
        for t in [0, 3, m.len - 1] {
            let f = dataset::frames::read_frame(origin, camera, m.len, t).unwrap();
            assert_eq!((f.width, f.height), (24, 16));
            // frame_rgb of the fixture writer: red (80 e + 9 t) mod 256, green 3 x, blue 200 - 60 e.
            let at = |x: usize| &f.rgb[3 * x..3 * x + 3];
            let want = |x: usize| [((80 * e + 9 * t) % 256) as u8, (3 * x) as u8, (200 - 60 * e) as u8];
            assert_eq!((at(0), at(5)), (&want(0)[..], &want(5)[..]), "episode {e} frame {t}");
        }
    }
    assert_eq!(DatasetInfo::read(&root).unwrap().unwrap().robot_type.as_deref(), Some("koch"));
}

/// Decoded frames of the v3.0 fixture's AV1 videos against the frames the writer encoded (mean
/// absolute difference per channel value, codec tolerance), read forward, backward and across
/// the episodes that share one mp4.
fn check_video_frames(project: &Project) {
    let want = |e: u64, t: usize| -> Vec<u8> {
        let mut f = Vec::with_capacity(84 * 84 * 3);
        for _y in 0..84 {
            for x in 0..84u64 {
                f.extend([((e * 80 + t as u64 * 9) % 256) as u8, (x * 3) as u8, (200 - e * 60) as u8]);
            }
        }
        f
    };
    for m in project.episodes() {
        let origin = m.origin.as_ref().unwrap();
        let cam = &origin.cameras[0];
        let mut source = dataset::frames::FrameSource::open(origin, cam, m.len).unwrap();
        let order: Vec<usize> = (0..m.len).chain([m.len, 3, 0, m.len / 2]).collect();
        for t in order {
            let f = source.frame(t).unwrap();
            assert_eq!((f.width, f.height), (84, 84), "{}", m.id);
            let w = want(origin.episode_index, t.min(m.len - 1));
            let mad = f.rgb.iter().zip(&w).map(|(a, b)| f64::from(a.abs_diff(*b))).sum::<f64>() / w.len() as f64;
            assert!(mad < 6.0, "{} frame {t}: mean abs difference {mad:.2}", m.id);
        }
    }
}

/// `import` fails with an error naming `names`, and leaves no project and no staging folder.
fn refused(format: Format, source: &Path, names: &str, says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("p");
    let e = dataset::import(format, source, &root, &ImportOptions::default()).unwrap_err().to_string();
    assert!(e.contains(names) && e.contains(says), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{e}: left {left:?}");
}

#[test]
fn bad_datasets_are_refused_with_the_file_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    // A truncated HDF5 file.
    let good = std::fs::read(fixtures().join("robomimic.hdf5")).unwrap();
    let cut = dir.path().join("cut.hdf5");
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    refused(Format::Robomimic, &cut, "cut.hdf5", "HDF5");
    // A few kB declaring 2^36 values per row: refused before any allocation (it aborted the
    // process with "memory allocation of 3023656976384 bytes failed").
    let huge = fixtures().join("robomimic_huge.hdf5");
    assert!(std::fs::metadata(&huge).unwrap().len() < 100_000);
    refused(Format::Robomimic, &huge, "robomimic_huge.hdf5", "at most");
    // A parquet file without the state column.
    refused(Format::Lerobot, &fixtures().join("lerobot_v30_nostate"), "file-000.parquet", "observation.state");
    // An info.json of a newer codebase version.
    let newer = dir.path().join("newer");
    fpl_tests::copy_dir(&fixtures().join("lerobot_v30"), &newer).unwrap();
    let info = newer.join("meta").join("info.json");
    let text = std::fs::read_to_string(&info).unwrap().replace("\"v3.0\"", "\"v4.0\"");
    std::fs::write(&info, text).unwrap();
    refused(Format::Lerobot, &newer, "info.json", "v4.0");
    // Hostile metadata: a rate of 0 or too large for f32, paths outside the dataset (absolute,
    // climbing out, or through a link), a camera of 60000 x 60000 pixels, a vector of 2^36 values.
    let edit = |name: &str, change: &dyn Fn(&mut Value)| {
        let d = dir.path().join(name);
        fpl_tests::copy_dir(&fixtures().join("lerobot_v30"), &d).unwrap();
        let info = d.join("meta").join("info.json");
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&info).unwrap()).unwrap();
        change(&mut v);
        std::fs::write(&info, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        d
    };
    refused(Format::Lerobot, &edit("fps0", &|v| v["fps"] = 0.into()), "info.json", "fps is 0");
    refused(Format::Lerobot, &edit("fps1e39", &|v| v["fps"] = 1e39.into()), "info.json", "fps is inf");
    let path = |p: &'static str| move |v: &mut Value| v["data_path"] = p.into();
    let abs = edit("abs", &path("/etc/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"));
    refused(Format::Lerobot, &abs, "info.json", "outside the dataset");
    let up = edit("up", &path("../chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"));
    refused(Format::Lerobot, &up, "info.json", "outside the dataset");
    let linked = edit("linked", &|_| {});
    let moved = dir.path().join("moved-data");
    std::fs::rename(linked.join("data"), &moved).unwrap();
    std::os::unix::fs::symlink(&moved, linked.join("data")).unwrap();
    refused(Format::Lerobot, &linked, "info.json", "outside the dataset");
    let huge = edit("huge", &|v| {
        let features = v["features"].as_object_mut().unwrap();
        let camera = features.values_mut().find(|f| f["dtype"] == "video").unwrap();
        camera["shape"] = serde_json::json!([60000, 60000, 3]);
    });
    refused(Format::Lerobot, &huge, "info.json", "60000 x 60000");
    let wide = edit("wide", &|v| v["features"]["observation.state"]["shape"] = serde_json::json!([1u64 << 36]));
    refused(Format::Lerobot, &wide, "info.json", "values per row");
    // A NaN timestamp in the episode metadata (pyarrow rewrites the column): it was written into
    // index.json as null, which no later command could read.
    let nan = edit("nan-time", &|_| {});
    let meta = nan.join("meta/episodes/chunk-000/file-000.parquet");
    let script = "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
                  t = pq.read_table(sys.argv[1])\n\
                  c = [n for n in t.column_names if n.endswith('/from_timestamp')][0]\n\
                  i = t.column_names.index(c)\n\
                  t = t.set_column(i, c, pa.array([float('nan')] * t.num_rows, type=pa.float64()))\n\
                  pq.write_table(t, sys.argv[1])\n";
    let out = Command::new(python()).arg("-c").arg(script).arg(&meta).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    refused(Format::Lerobot, &nan, "file-000.parquet", "from_timestamp NaN");
    // An mp4 shorter than its episode.
    refused(Format::Lerobot, &fixtures().join("lerobot_v30_shortvideo"), "file-001.mp4", "needs");
    // A key the file does not have.
    let e = dataset::import(
        Format::Robomimic,
        &fixtures().join("robomimic.hdf5"),
        &dir.path().join("k"),
        &ImportOptions { obs_keys: Some(vec!["joint_pos".into()]), cameras: None },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("robomimic.hdf5") && e.contains("joint_pos") && e.contains("robot0_eef_pos"), "{e}");
    // An existing project is never touched.
    let p = dir.path().join("existing");
    dataset::import(Format::Lerobot, &fixtures().join("lerobot_v21"), &p, &ImportOptions::default()).unwrap();
    let before = std::fs::read(p.join("episodes").join("index.json")).unwrap();
    let e =
        dataset::import(Format::Lerobot, &fixtures().join("lerobot_v30"), &p, &ImportOptions::default()).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");
    assert_eq!(std::fs::read(p.join("episodes").join("index.json")).unwrap(), before);
}

/// Labels that follow the fixture's synthetic "height" of each demo (no oracle: the imported
/// project has no simulator), then a reward model, then the LeRobot parquet export.
#[test]
fn reward_trains_on_imported_state_and_labels_go_back_out_as_parquet() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("p");
    dataset::import(Format::Robomimic, &fixtures().join("robomimic.hdf5"), &root, &ImportOptions::default()).unwrap();
    let project = Project::open(&root).unwrap();
    let heights: Vec<f64> =
        expected()["robomimic"].as_array().unwrap().iter().map(|d| d["height"].as_f64().unwrap()).collect();
    let mut store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let mut rng = fpl_core::rng::Rng::new(7);
    let mut seen = std::collections::HashSet::new();
    while seen.len() < 60 {
        let (a, b) = (rng.below(16), rng.below(16));
        if a == b || !seen.insert((a.min(b), a.max(b))) {
            continue;
        }
        let verdict = if heights[a] > heights[b] { Verdict::A } else { Verdict::B };
        store
            .append_pair(PairRecord {
                id: String::new(),
                annotator: "script".into(),
                a: format!("demo_{a}"),
                b: format!("demo_{b}"),
                started_unix_ms: 1,
                ended_unix_ms: 2,
                labels: vec![AxisLabel { axis: "lifted it high".into(), verdict, seconds: 1.5, marks: Vec::new() }],
                submission: String::new(),
                content: project.content_of(&format!("demo_{a}"), &format!("demo_{b}")),
            })
            .unwrap();
    }
    let encoder = fpl_core::axes::TextEncoder::load_default().unwrap();
    let cache = fpl_core::eval::experiment::confirm_axes(&project, &encoder).unwrap();
    let opts = fpl_core::reward::RewardOptions { epochs: 60, stride: 2, ..Default::default() };
    let trained = fpl_core::reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
    let acc = trained.stats.val_acc[0].unwrap();
    assert!(acc >= 0.8, "held-out accuracy on imported state: {acc:.3}");
    let loaded = fpl_core::reward::load(&project, None).unwrap();
    // The reward's scores follow the synthetic height across all demos.
    let z: Vec<f64> = (0..16).map(|i| f64::from(loaded.standardized(&format!("demo_{i}")).unwrap()[0])).collect();
    let corr = fpl_core::eval::experiment::correlation(&z, &heights);
    assert!(corr > 0.8, "score vs height: {corr:.3}");

    let out = dir.path().join("labels.parquet");
    let done = dataset::export::export_lerobot(&project, Some(&loaded), &out).unwrap();
    assert_eq!((done.rows, done.pairs), (60, 60));
    let read_back = Command::new(python())
        .arg("-c")
        .arg(
            "import json, sys, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]).to_pydict(); \
             print(json.dumps(t))",
        )
        .arg(&out)
        .output()
        .unwrap();
    assert!(read_back.status.success(), "{}", String::from_utf8_lossy(&read_back.stderr));
    let t: Value = serde_json::from_slice(&read_back.stdout).unwrap();
    let axis = &loaded.model.config.axes[0];
    for col in ["pair_id", "episode_index_a", "episode_index_b", "axis", "verdict", "annotator", "seconds", "task_a"] {
        assert_eq!(t[col].as_array().unwrap().len(), 60, "{col}");
    }
    assert_eq!(t["task_a"][0], "Lift", "the task's words go out with the labels");
    // The CSV export carries them too.
    let csv = dir.path().join("labels.csv");
    fpl_core::data::export_prefs(&project, fpl_core::data::PrefsFormat::Csv, &csv).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("pair,a,b,axis,verdict,annotator,seconds,marks,task_a,task_b\n"), "{text}");
    assert!(text.lines().nth(1).is_some_and(|l| l.ends_with(",Lift,Lift")), "{text}");
    check_offline_policy(&project, &loaded);
    let (ia, ib) = (t["episode_index_a"].as_array().unwrap(), t["episode_index_b"].as_array().unwrap());
    let sa = t[format!("score_a/{axis}")].as_array().unwrap();
    for r in 0..60 {
        let a = ia[r].as_u64().unwrap() as usize;
        let want = if heights[a] > heights[ib[r].as_u64().unwrap() as usize] { "A" } else { "B" };
        assert_eq!(t["verdict"][r], want, "row {r}");
        assert!((sa[r].as_f64().unwrap() - z[a]).abs() < 1e-5, "row {r}: score of episode {a}");
    }
}

#[test]
fn python_mujoco_loads_and_steps_every_scene_under_assets() {
    let assets = fpl_core::paths::assets_dir();
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&assets)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "xml"))
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 2, "{}: {scenes:?}", assets.display());
    for scene in scenes {
        let out = Command::new(python())
            .arg("-c")
            .arg(
                "import sys, mujoco; m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)\n\
                 for _ in range(50): mujoco.mj_step(m, d)\n\
                 print(m.nbody, d.time)",
            )
            .arg(&scene)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}: {}", scene.display(), String::from_utf8_lossy(&out.stderr));
        let said = String::from_utf8_lossy(&out.stdout);
        let time: f64 = said.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(time > 0.0, "{}: {said}", scene.display());
    }
}

/// `fpl policy train` offline on imported state (no simulator): a reward-conditioned policy
/// trained on the demos predicts their motion better than their mean action does (the first
/// three action values, the end effector's motion, at every tenth step of every demo).
fn check_offline_policy(project: &Project, reward: &fpl_core::reward::LoadedReward) {
    let settings = fpl_core::methods::task_settings(TaskKind::Dataset).unwrap();
    let mut opts = settings.policy_options();
    opts.train.steps = 1500;
    let recipe = fpl_core::methods::recipe(project, fpl_core::methods::Method::Fpl).unwrap();
    let trained = fpl_core::policy::train_on(project, &recipe, &opts, &mut |_| true).unwrap();
    let policy = &trained.policy;
    assert!(policy.config.norm.grip_offset.is_none());
    let needed = policy.config.net.frames_needed();
    let mut rng = fpl_core::rng::Rng::new(3);
    let episodes: Vec<_> = project.episodes().iter().map(|m| project.load_episode(&m.id).unwrap()).collect();
    let mut mean = [0.0f64; 3];
    let mut n = 0.0;
    for e in &episodes {
        for t in 0..e.meta.len {
            for (d, m) in mean.iter_mut().enumerate() {
                *m += f64::from(e.action(t)[d]);
            }
            n += 1.0;
        }
    }
    let mean = mean.map(|m| m / n);
    let (mut err_policy, mut err_mean, mut count) = (0.0, 0.0, 0.0);
    for e in &episodes {
        let z = reward.standardized(&e.meta.id).unwrap();
        for t in (0..e.meta.len).step_by(10) {
            let frames: Vec<&[f32]> = (0..needed).map(|k| e.obs((t + k + 1).saturating_sub(needed))).collect();
            let acts = policy.sample_actions(&frames, t, &z, &mut rng).unwrap();
            assert_eq!(acts[0].len(), 7, "every action value of the recording");
            for d in 0..3 {
                let want = f64::from(e.action(t)[d]);
                err_policy += (f64::from(acts[0][d]) - want).abs();
                err_mean += (mean[d] - want).abs();
            }
            count += 1.0;
        }
    }
    let (ep, em) = (err_policy / count, err_mean / count);
    eprintln!("offline policy: mean abs error {ep:.4} per value, the mean action's {em:.4}");
    assert!(ep < 0.6 * em, "policy error {ep:.4} vs the mean action's {em:.4}");
}
