//! Camera frames for the browser, natively: `fpl export-web --frames` puts an imported LeRobot
//! dataset's (AV1 video) frames into the bundle and the bundle's workspace shows them; `fpl
//! serve` sends each frame of an episode it handed to the annotator, and nothing else. Both are
//! compared with the frame the one decoder reads from the video (mean absolute difference per
//! channel, of 255).
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use fpl_app::frames::{Fetched, decode_jpeg};
use fpl_app::serve::client;
use fpl_core::data::Project;
use fpl_core::dataset::frames::read_frame;

/// How far a JPEG frame may be from the decoder's (JPEG at quality 80 to 90 on these frames
/// differs by under 2 of 255 on average).
const MAX_MEAN_DIFF: f64 = 3.0;

fn imported(dir: &Path) -> Project {
    let source = common::dataset_fixtures().join("lerobot_v30");
    fpl_core::dataset::import(
        fpl_core::dataset::Format::Lerobot,
        &source,
        dir,
        &fpl_core::dataset::ImportOptions::default(),
    )
    .unwrap();
    Project::open(dir).unwrap()
}

/// The decoder's frame `t` of episode `id`'s first camera.
fn decoded(project: &Project, id: &str, t: usize) -> (usize, usize, Vec<u8>) {
    let m = project.episode_meta(id).unwrap();
    let o = m.origin.as_ref().unwrap();
    let f = read_frame(o, &o.cameras[0], m.len, t).unwrap();
    (f.width as usize, f.height as usize, f.rgb)
}

fn mean_diff(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| f64::from(x.abs_diff(*y))).sum::<f64>() / a.len() as f64
}

fn rgb(img: &egui::ColorImage) -> Vec<u8> {
    img.pixels.iter().flat_map(|p| [p.r(), p.g(), p.b()]).collect()
}

#[test]
fn a_bundle_with_frames_shows_each_frame_of_every_imported_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("imported");
    let project = imported(&dir);
    let out = fpl_app::cli::export_web::run(&dir, Some(&tmp.path().join("b.fplweb")), true).unwrap();
    assert!(out.contains("MB"), "{out}");
    let bytes = std::fs::read(tmp.path().join("b.fplweb")).unwrap();
    let folder = common::dataset_fixtures().to_string_lossy().into_owned();
    assert!(!bytes.windows(folder.len()).any(|w| w == folder.as_bytes()), "the bundle names no file of this machine");
    let without = fpl_app::bundle::export_bundle(&dir, false).unwrap();
    assert!(bytes.len() > without.len(), "the frames are in the bundle");
    let bundle = fpl_app::bundle::parse_bundle(&bytes).unwrap();
    let (ws, _) = bundle.into_workspace(Vec::new(), Box::new(|_: &[fpl_core::data::StoreEntry]| {})).unwrap();
    let feed = ws.frames.as_ref().expect("a bundle with frames gives its workspace a feed");
    assert!((ws.rate_hz - 10.0).abs() < 1e-9, "plays at the recording's 10 fps, not {}", ws.rate_hz);
    let mut worst: f64 = 0.0;
    for m in project.episodes() {
        for t in 0..=m.len {
            let Fetched::Ready(img) = feed.frame(&m.id, 0, t) else { panic!("episode {} frame {t}: no frame", m.id) };
            let (w, h, want) = decoded(&project, &m.id, t);
            assert_eq!(img.size, [w, h], "84 x 84 frames are under the bundle's side and keep their size");
            worst = worst.max(mean_diff(&rgb(&img), &want));
        }
    }
    eprintln!("bundle frames: the worst differs from the decoder's by {worst:.2} of 255 on average");
    assert!(worst < MAX_MEAN_DIFF, "the worst frame differs by {worst:.2} of 255 on average");
    assert!(matches!(feed.frame("episode_000000", 1, 0), Fetched::Failed(_)), "no second camera");
    let plain = fpl_app::bundle::parse_bundle(&without).unwrap();
    let (ws, _) = plain.into_workspace(Vec::new(), Box::new(|_: &[fpl_core::data::StoreEntry]| {})).unwrap();
    assert!(ws.frames.is_none(), "a bundle without --frames has no feed (the page shows state plots)");
}

#[test]
fn the_server_sends_the_frames_of_handed_episodes_only() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("imported");
    let project = imported(&dir);
    let fpl = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_fpl")).args(args).output().unwrap();
    let tokens: Vec<String> = ["ann", "bob"]
        .iter()
        .map(|name| {
            let out = fpl(&["serve", "add-annotator", name, "--project", dir.to_str().unwrap()]);
            let text = String::from_utf8(out.stdout).unwrap();
            text.lines().find_map(|l| l.strip_prefix("token ")).unwrap().to_owned()
        })
        .collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_fpl"))
        .args(["serve", "--project", dir.to_str().unwrap(), "--bind", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let port = client::port_of(&mut child).unwrap();
    let get = |path: &str, token: Option<&str>| client::request(port, "GET", path, token, "").unwrap();
    let first = &project.episodes()[0].id;
    assert_eq!(get(&format!("/api/frame?episode={first}&t=0"), None).0, 401, "no token");
    assert_eq!(get(&format!("/api/frame?episode={first}&t=0"), Some(&tokens[1])).0, 403, "bob was handed nothing yet");
    let (_, next) = client::json(port, "GET", "/api/next", Some(&tokens[0]), "").unwrap();
    let (a, b) = client::pair_of(&next).unwrap();
    let mut worst: f64 = 0.0;
    for id in [&a, &b] {
        let len = project.episode_meta(id).unwrap().len;
        for t in [0, 1, len / 2, len - 1, len + 3] {
            let (status, body) = get(&format!("/api/frame?episode={id}&camera=0&t={t}"), Some(&tokens[0]));
            assert_eq!(status, 200, "{id} frame {t}: {}", String::from_utf8_lossy(&body));
            let img = decode_jpeg(&body).unwrap();
            let (w, h, want) = decoded(&project, id, t.min(len - 1));
            assert_eq!(img.size, [w, h]);
            worst = worst.max(mean_diff(&rgb(&img), &want));
        }
    }
    eprintln!("served frames: the worst differs from the decoder's by {worst:.2} of 255 on average");
    assert!(worst < MAX_MEAN_DIFF, "the worst served frame differs by {worst:.2} of 255 on average");
    let (status, body) = get(&format!("/api/frame?episode={a}&camera=1&t=0"), Some(&tokens[0]));
    assert_eq!(status, 404, "{}", String::from_utf8_lossy(&body));
    assert!(String::from_utf8_lossy(&body).contains("1 camera"), "{}", String::from_utf8_lossy(&body));
    assert_eq!(get(&format!("/api/frame?episode={a}&t=x"), Some(&tokens[0])).0, 400, "a step that is no number");
    let unhanded = project.episodes().iter().map(|m| &m.id).find(|id| **id != a && **id != b).unwrap();
    assert_eq!(get(&format!("/api/frame?episode={unhanded}&t=0"), Some(&tokens[0])).0, 403, "not in ann's pair");
    let _ = child.kill();
    let _ = child.wait();
}
