//! Fuzzing the web bundle reader: mutated bundles (bytes, or values of the manifest) are refused
//! with a sentence or open into a workspace whose model statistics fit its curves; never a panic.
//! 2 000 cases here; `scripts/fuzz.sh` runs 100 000.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use fpl_app::bundle::{export_bundle, parse_bundle};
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
