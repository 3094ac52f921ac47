//! The Data view: filters, preview, and the file actions behind its dialogs (export, import).
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

mod common;

use egui_kittest::kittest::Queryable as _;
use fpl_app::jobs::PickPurpose;
use fpl_core::data::{AxisLabel, PairRecord, PreferenceStore, Verdict};

fn pair(a: &str, b: &str, who: &str, axis: &str) -> PairRecord {
    PairRecord {
        id: String::new(),
        annotator: who.into(),
        a: a.into(),
        b: b.into(),
        started_unix_ms: 1,
        ended_unix_ms: 2,
        labels: vec![AxisLabel { axis: axis.into(), verdict: Verdict::B, seconds: 0.5, marks: Vec::new() }],
        submission: String::new(),
        content: Vec::new(),
    }
}

#[test]
fn filters_hide_episodes_and_a_click_previews_one() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let failed = project.episodes().iter().find(|m| !m.success).unwrap().id.clone();
    let mut h = common::workbench_with_project(dir.path());
    h.get_by_label("Data").click();
    h.run_steps(2);
    h.get_by_label(&failed);
    h.state_mut().data.filters.success = Some(true);
    h.run_steps(2);
    assert!(h.query_by_label(&failed).is_none(), "a failed episode is listed under success = yes");
    h.get_by_label("2 of 3 episodes");
    h.state_mut().data.filters.success = None;
    h.run_steps(2);
    h.get_by_label(&failed).click();
    common::settle(&mut h);
    assert_eq!(h.state().data.selected.as_deref(), Some(failed.as_str()));
    // The preview's metadata grid shows the episode's length.
    let len = project.episode_meta(&failed).unwrap().len;
    h.get_by_label(&format!("{len} steps ({:.1} s)", len as f64 / 20.0));
}

#[test]
fn export_csv_and_fpl_layout_then_import_a_jsonl_store() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let ids: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    PreferenceStore::open(&project.prefs_path()).unwrap().append_pair(pair(&ids[0], &ids[1], "me", "speed")).unwrap();
    let mut h = common::workbench_with_project(dir.path());
    let ctx = h.ctx.clone();
    let out = tempfile::tempdir().unwrap();

    let csv = out.path().join("prefs.csv");
    h.state_mut().on_picked(PickPurpose::ExportCsv, Some(csv.clone()), &ctx);
    common::settle(&mut h);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.contains("speed") && text.contains(&ids[0]), "{text}");

    let layout = out.path().join("fpl");
    std::fs::create_dir_all(&layout).unwrap();
    h.state_mut().on_picked(PickPurpose::ExportFplFolder, Some(layout.clone()), &ctx);
    common::settle(&mut h);
    assert!(std::fs::read_dir(&layout).unwrap().count() >= 1, "nothing exported into {}", layout.display());

    // Another annotator's store file, imported: the workbench re-reads the store.
    let other = out.path().join("other.jsonl");
    PreferenceStore::open(&other).unwrap().append_pair(pair(&ids[1], &ids[2], "you", "gentle")).unwrap();
    h.state_mut().on_picked(PickPurpose::ImportJsonl, Some(other), &ctx);
    common::settle(&mut h);
    assert_eq!(h.state().workspace.as_ref().unwrap().active_pairs.len(), 2, "{:?}", h.state().error);
    assert!(h.state().workspace.as_ref().unwrap().vocabulary().iter().any(|(v, _)| v == "gentle"));
    assert_eq!(PreferenceStore::open(&project.prefs_path()).unwrap().active_pairs().len(), 2);

    // A cancelled dialog is a notice, not an error.
    h.state_mut().on_picked(PickPurpose::ImportJsonl, None, &ctx);
    h.run_steps(1);
    assert!(h.state().error.is_none());
}

#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        Err("a folder has no bytes".into())
    }
}

#[test]
fn dropping_a_project_folder_opens_it() {
    let dir = tempfile::tempdir().unwrap();
    common::small_project(dir.path(), 2);
    let mut h = egui_kittest::Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_eframe(|cc| fpl_app::WorkbenchApp::fresh(cc));
    h.run_steps(2);
    assert!(h.state().workspace.is_none());
    // Its fpl.toml works as well as the folder.
    h.input_mut().dropped_files.push(std::sync::Arc::new(Dropped(dir.path().join("fpl.toml"))));
    common::settle(&mut h);
    let ws = h.state().workspace.as_ref().expect("the dropped project is open");
    assert_eq!(ws.root(), dir.path());
    assert_eq!(ws.project.episodes().len(), 2);
}

/// The Annotators panel: labels another process writes into the store (as `fpl serve` does) show
/// up without reopening the project, with per-person counts and the agreement on a pair two
/// people judged.
#[test]
fn the_annotators_panel_follows_labels_written_by_another_process() {
    let dir = tempfile::tempdir().unwrap();
    let project = common::small_project(dir.path(), 3);
    let ids: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    let mut h = common::workbench_with_project(dir.path());
    h.get_by_label("Data").click();
    h.run_steps(2);
    h.get_by_label("No labels yet.");
    let mut store = PreferenceStore::open(&project.prefs_path()).unwrap();
    store.append_pair(pair(&ids[0], &ids[1], "ann", "speed")).unwrap();
    store.append_pair(pair(&ids[1], &ids[0], "bob", "Speed")).unwrap(); // shown swapped: B there is A here
    store.append_pair(pair(&ids[1], &ids[2], "bob", "gentle")).unwrap();
    let start = std::time::Instant::now();
    while h.query_by_label("Cohen's kappa").is_none() {
        assert!(start.elapsed().as_secs() < 30, "the panel never showed the new labels");
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    common::settle(&mut h);
    h.get_by_label("ann");
    h.get_by_label("bob");
    h.get_by_label("gentle 1, speed 1"); // bob's labels per axis ("Speed" is "speed")
    // ann says B on (0, 1); bob says B on (1, 0), which is A on (0, 1): they disagree.
    h.get_by_label("0%");
}

/// The workbench on a small project in `dir/start`, with the Data view's "Import dataset..."
/// window open, its imports run by the `fpl` binary.
fn import_window(dir: &std::path::Path) -> egui_kittest::Harness<'static, fpl_app::WorkbenchApp> {
    common::small_project(&dir.join("start"), 3);
    let mut h = common::workbench_with_project(&dir.join("start"));
    h.get_by_label("Data").click();
    h.run_steps(2);
    h.get_by_label("Import dataset...").click();
    h.run_steps(2);
    h.state_mut().data.import.exe = Some(env!("CARGO_BIN_EXE_fpl").into());
    h
}

/// The Data view's "Import dataset..." window: a folder that is no dataset is named so and cannot
/// be imported; a dataset the importer refuses shows `fpl import`'s own error and writes nothing;
/// a LeRobot dataset is imported by `fpl import` in a child process and the new project opened.
#[test]
fn the_import_window_refuses_what_fpl_import_refuses_and_opens_what_it_imports() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = import_window(dir.path());

    let plain = dir.path().join("plain");
    std::fs::create_dir(&plain).unwrap();
    h.state_mut().data.import.set_source(&plain);
    h.run_steps(2);
    h.get_by_label_contains("a folder without meta/info.json");
    h.get_by_label("Import").click();
    h.run_steps(2);
    assert!(!h.state().data.import.is_busy(), "a folder that is no dataset was imported");

    // meta/info.json is there (so it is detected as LeRobot) but it is not JSON.
    let broken = dir.path().join("broken");
    std::fs::create_dir_all(broken.join("meta")).unwrap();
    std::fs::write(broken.join("meta/info.json"), "{ not json").unwrap();
    let refused = dir.path().join("refused-project");
    h.state_mut().data.import.set_source(&broken);
    h.state_mut().data.import.project = refused.display().to_string();
    h.run_steps(2);
    h.get_by_label("LeRobot");
    h.get_by_label("Import").click();
    common::settle(&mut h);
    let shown = h.state().data.import.error.clone().unwrap_or_default();
    let cli = std::process::Command::new(env!("CARGO_BIN_EXE_fpl"))
        .args(["import", broken.to_str().unwrap(), "--project", refused.to_str().unwrap()])
        .output()
        .unwrap();
    let cli = String::from_utf8_lossy(&cli.stderr);
    assert!(shown.contains("info.json") && cli.trim() == format!("error: {shown}"), "window: {shown}\ncli: {cli}");
    h.get_by_label(&shown);
    assert!(!refused.exists(), "a refused import wrote {}", refused.display());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3, "a staging folder was left behind");

    // A dataset path typed (not chosen), the new project's field left empty: it goes beside the
    // dataset, named after it, as the field's hint says.
    let source = dir.path().join("lab-data");
    fpl_tests::copy_dir(&common::dataset_fixtures().join("lerobot_v30"), &source).unwrap();
    let project = dir.path().join("lab-data-project");
    h.state_mut().data.import.source = source.display().to_string();
    h.state_mut().data.import.project.clear();
    h.run_steps(2);
    h.get_by_label("Import").click();
    common::settle(&mut h);
    let ws = h.state().workspace.as_ref().expect("the imported project is open");
    let ws_episodes = ws.project.episodes().len();
    assert_eq!(ws.root(), project.as_path());
    assert_eq!(ws.project.task(), fpl_core::data::TaskKind::Dataset);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(source.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(Some(ws.project.episodes().len() as u64), info["total_episodes"].as_u64());
    assert!(!h.state().data.import.open, "the window stays open after the import");
    // The status bar says what `fpl import` says about it: what was read, into where.
    let notice = h.state().notice.clone().unwrap_or_default();
    let expected = format!("imported {ws_episodes} lerobot episodes");
    assert!(notice.starts_with(&expected) && notice.contains(&project.display().to_string()), "{notice}");
}

/// Cancel stops a running import: a file that hangs libhdf5 (refused only after the 30 s stall
/// limit) is cancelled at once, the window says so, and nothing is written beside the project.
#[test]
fn cancel_stops_a_running_import_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = import_window(dir.path());
    let hangs =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/hostile/robomimic_heap_loop.hdf5");
    let project = dir.path().join("hung");
    h.state_mut().data.import.set_source(&hangs);
    h.state_mut().data.import.project = project.display().to_string();
    h.run_steps(2);
    h.get_by_label("Import").click();
    h.run_steps(2);
    assert!(h.state().data.import.is_busy());
    // Long enough for the child to be inside libhdf5's loop.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    h.run_steps(1);
    let t = std::time::Instant::now();
    h.get_by_label("Cancel").click();
    while h.state().data.import.is_busy() && t.elapsed() < std::time::Duration::from_secs(20) {
        h.run_steps(1);
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let shown = h.state().data.import.error.clone().unwrap_or_default();
    assert!(shown.contains("cancelled") && shown.contains("nothing was imported"), "{shown}");
    h.get_by_label(&shown);
    assert!(!project.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "a staging folder was left behind");
}
