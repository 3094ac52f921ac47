//! MuJoCo is really linked: a box dropped on a plane comes to rest at its half-height.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::sim::{MjData, load_mjcf, mujoco_version};

#[test]
fn linked_library_is_3_17() {
    let version = mujoco_version();
    assert!(version.starts_with("3.17"), "linked MuJoCo reports {version}");
}

#[test]
fn dropped_box_rests_on_plane_at_half_height() {
    let model = load_mjcf(&fpl_core::paths::assets_dir().join("box_on_plane.xml")).unwrap();
    let mut data = MjData::new(&model);
    let box_id = model.body("box").unwrap().id;
    assert!((data.xpos()[box_id][2] - 0.0).abs() < 1e-9, "xpos is zero before the first step");
    let steps = (2.0 / model.opt().timestep).round() as usize;
    assert_eq!(steps, 1000);
    let mut min_z = f64::MAX;
    for _ in 0..steps {
        data.step();
        min_z = min_z.min(data.xpos()[box_id][2]);
    }
    let z = data.xpos()[box_id][2];
    assert!((z - 0.05).abs() < 1e-3, "box centre at z = {z}, expected 0.05 +/- 0.001");
    assert!(min_z < 0.06, "the box fell (lowest z {min_z})");
    let speed: f64 = data.qvel().iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 1e-2, "box still moving at {speed} after 2 s");
}

#[test]
fn missing_mjcf_names_the_file() {
    let err = load_mjcf(std::path::Path::new("/nonexistent/scene.xml")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/scene.xml"), "{err}");
}

/// The task scenes load from `assets/` as they are, the way MuJoCo's own tools (`python -m
/// mujoco.viewer --mjcf assets/bimodal_square.xml`) load them: the same C loader resolves their
/// `<include file="gripper.xml"/>` next to the file, and the model is the one the tasks compile.
#[test]
fn task_scenes_load_from_disk_with_their_included_gripper() {
    for (file, xml) in [
        ("bimodal_square.xml", include_str!("../../assets/bimodal_square.xml")),
        ("object_rearrangement.xml", include_str!("../../assets/object_rearrangement.xml")),
    ] {
        let from_disk = load_mjcf(&fpl_core::paths::assets_dir().join(file)).unwrap();
        assert!(from_disk.body("hand").is_some(), "{file}: no gripper");
        let in_memory = fpl_core::sim::world::compile(xml).unwrap();
        let sizes = |m: &fpl_core::sim::MjModel| (m.ffi().nbody, m.ffi().ngeom, m.ffi().nq, m.ffi().neq);
        assert_eq!(sizes(&from_disk), sizes(&in_memory), "{file}");
    }
}
