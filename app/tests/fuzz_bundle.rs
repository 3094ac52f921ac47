//! Fuzzing the web bundle reader: mutated bundles (bytes, or values of the manifest) are refused
//! with a sentence or open into a workspace whose model statistics fit its curves and whose
//! camera frames decode or fail with a sentence; never a panic. 2 000 cases per target here;
//! `scripts/fuzz.sh` runs 100 000.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use fpl_app::bundle::{export_bundle, parse_bundle};
use fpl_app::frames::Fetched;
use fpl_tests::fuzz;

#[test]
fn a_mutated_bundle_is_refused_or_opens_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("proj");
    common::labelled_project(&dir, true);
    let seed = fuzz::SafetensorsSeed::new(export_bundle(&dir, false).unwrap(), "fpl_web_bundle");
    let open = |bytes: &[u8]| -> bool {
        let Ok(bundle) = parse_bundle(bytes) else { return false };
        let k = bundle.manifest.model.as_ref().map(|m| m.stats.axes.len());
        for (id, c) in &bundle.curves {
            assert_eq!(Some(c.len()), k, "curves of {id} fit the model's axes");
        }
        let Ok((ws, model)) = bundle.into_workspace(Vec::new(), Box::new(|_| {})) else { return false };
        if let Some(m) = model {
            let n = m.axes().len();
            assert!(m.stats.mu.len() == n && m.stats.sigma.len() == n, "statistics fit the axes");
        }
        drop(ws);
        true
    };
    fuzz::run("bundle", fuzz::cases(2000), &mut |_, b| open(b), &mut |m, keep| {
        let input = seed.mutate(m);
        keep("bundle.fplweb", input.clone());
        open(&input)
    });
    assert!(open(&seed.bytes), "the bundle itself opens");
}

/// The bundle of an imported LeRobot dataset with its camera frames (`--frames`), mutated: every
/// frame of every camera of an opened bundle decodes or fails with a sentence.
#[test]
fn a_mutated_bundle_with_frames_is_refused_or_its_frames_decode_or_fail() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("imported");
    let source = common::dataset_fixtures().join("lerobot_v30");
    let options = fpl_core::dataset::ImportOptions::default();
    fpl_core::dataset::import(fpl_core::dataset::Format::Lerobot, &source, &dir, &options).unwrap();
    let seed = fuzz::SafetensorsSeed::new(export_bundle(&dir, true).unwrap(), "fpl_web_bundle");
    let open = |bytes: &[u8]| -> bool {
        let Ok(bundle) = parse_bundle(bytes) else { return false };
        let Ok((ws, _)) = bundle.into_workspace(Vec::new(), Box::new(|_| {})) else { return false };
        let Some(feed) = &ws.frames else { return false };
        let mut all = true;
        for m in ws.project.episodes() {
            let cameras = m.origin.as_ref().map_or(0, |o| o.cameras.len());
            for camera in 0..=cameras {
                for t in [0, m.len / 2, m.len + 1] {
                    all &= matches!(feed.frame(&m.id, camera, t), Fetched::Ready(_)) || camera == cameras;
                }
            }
        }
        all
    };
    fuzz::run("bundle-frames", fuzz::cases(2000), &mut |_, b| open(b), &mut |m, keep| {
        let input = seed.mutate(m);
        keep("bundle.fplweb", input.clone());
        open(&input)
    });
    assert!(open(&seed.bytes), "the bundle itself opens and every frame decodes");
}
