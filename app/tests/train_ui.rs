//! The Train view: a reward model trained from the UI appears in the project and in the Inspect
//! view without a restart; a running job survives a view switch and a cancelled one saves
//! nothing; a job that fails on bad data shows its error and leaves the previous model current.
#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use egui_kittest::kittest::Queryable as _;

#[test]
fn a_reward_model_trained_from_the_ui_appears_and_refreshes_the_curves() {
    let dir = tempfile::tempdir().unwrap();
    common::labelled_project(dir.path(), false);
    let mut h = common::workbench_with_project(dir.path());
    assert!(h.state().workspace.as_ref().unwrap().scores.is_none());
    h.get_by_label("Train").click();
    h.run_steps(2);
    h.state_mut().train.reward.epochs = 2;
    h.state_mut().train.reward.stride = 16;
    h.get_by_label("Train reward model").click();
    h.run_steps(2);
    // Switching views does not stop the job (a job seen running across a switch: see below).
    h.get_by_label("Inspect").click();
    h.run_steps(2);
    common::settle(&mut h);

    let name = fpl_core::reward::current_model(dir.path()).expect("a model was registered");
    assert!(dir.path().join("models").join(&name).join("model.safetensors").is_file());
    let done = &h.state().train_jobs.history[0];
    assert!(done.result.is_ok(), "{:?}", done.result);
    // Bimodal Square's settings refit on every pair after the split run: its epochs count too.
    let refit = fpl_core::methods::task_settings(fpl_core::data::TaskKind::BimodalSquare).unwrap().reward.refit;
    assert_eq!(done.live.loss.len(), if refit { 4 } else { 2 }, "one loss point per epoch");
    assert_eq!(done.live.val_acc.len(), done.live.axes.len());
    // The scores and the Inspect curves are refreshed without reopening the project.
    assert!(h.state().workspace.as_ref().unwrap().scores.is_some());
    assert_eq!(h.state().inspect.model().map(|m| m.name().to_owned()), Some(name.clone()));
    h.get_by_label("Train").click();
    h.run_steps(2);
    h.get_by_label(&format!("{name} (current)"));

    // Bad data: a truncated episode file. The job fails, says why, and the model stays current.
    let episode = dir.path().join("episodes").join("demo-00002.safetensors");
    std::fs::write(&episode, b"not a safetensors file").unwrap();
    h.state_mut().train.reward.seed = 9;
    h.get_by_label("Train reward model").click();
    common::settle(&mut h);
    let failed = h.state().train_jobs.history.last().unwrap();
    let err = failed.result.clone().unwrap_err();
    assert!(err.contains("demo-00002") && err.contains("previous model stays current"), "{err}");
    h.get_by_label(&err);
    assert_eq!(fpl_core::reward::current_model(dir.path()), Some(name));
}

#[test]
fn a_running_job_survives_a_view_switch_and_cancelling_it_saves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    common::labelled_project(dir.path(), false);
    let mut h = common::workbench_with_project(dir.path());
    h.get_by_label("Train").click();
    h.run_steps(2);
    // The form's most epochs, every observation a token: far more work than can finish while
    // the test looks, so the job is surely still running.
    let epochs = 1000;
    h.state_mut().train.reward.epochs = epochs;
    h.state_mut().train.reward.stride = 1;
    h.get_by_label("Train reward model").click();
    h.run_steps(2);
    assert_eq!(h.state().train_jobs.running.len(), 1);
    h.get_by_label("Inspect").click();
    h.run_steps(2);
    assert_eq!(h.state().train_jobs.running.len(), 1, "switching views does not stop the job");
    assert!(h.query_by_label(&format!("Reward (text, {epochs} epochs)")).is_some(), "the status bar names the job");
    h.get_by_label("Train").click();
    h.run_steps(2);
    h.get_by_label("Cancel").click();
    common::settle(&mut h);
    let done = h.state().train_jobs.history.last().unwrap();
    let err = done.result.clone().unwrap_err();
    assert!(err.contains("cancelled"), "{err}");
    assert!(done.live.done < epochs);
    assert_eq!(fpl_core::reward::current_model(dir.path()), None);
}
