//! The Steer view's outcome: success, peg and time to first success when the episode ends, and
//! one click to add it to the project as a rollout (targets recorded) for annotation.

use poll_promise::Promise;

use super::SteerView;
use crate::workspace::Workspace;

/// Adds `episode` to the project in `root` (re-opened here, off the UI thread).
pub fn add_rollout(root: &std::path::Path, episode: &fpl_core::data::Episode) -> Result<String, String> {
    let mut project =
        fpl_core::data::Project::open(root).map_err(|e| format!("cannot open {}: {e}", root.display()))?;
    project.add_episodes(std::slice::from_ref(episode)).map_err(|e| format!("cannot add {}: {e}", episode.meta.id))?;
    Ok(format!("Added rollout {} to the project ({} episodes)", episode.meta.id, project.episodes().len()))
}

impl SteerView {
    pub(super) fn outcome_ui(&mut self, ui: &mut egui::Ui, ws: &Workspace) {
        let Some(end) = self.live.end.clone() else { return };
        ui.heading("Outcome");
        let verdict = if end.success { "success" } else { "no success" };
        let detail = match end.outcome {
            fpl_core::data::Outcome::Square { peg } => format!("nut on peg: {}", peg.name()),
            fpl_core::data::Outcome::Rearrangement(r) => {
                format!("bread placed: {}, can placed: {}", r.bread_placed, r.can_placed)
            }
            fpl_core::data::Outcome::Unknown => "no simulator outcome".to_owned(),
        };
        ui.label(format!("{verdict}; {detail}"));
        ui.label(match end.first_success_step {
            Some(s) => format!("T1S: {s} steps ({:.1} s)", s as f64 / fpl_core::sim::CONTROL_HZ),
            None => "T1S: -".to_owned(),
        });
        ui.weak(format!("{} steps", end.steps));
        let Some(ep) = self.live.episode.clone() else { return };
        let added = ws.project.episode_meta(&ep.meta.id).is_some();
        let busy = self.add_job.is_some();
        if ui
            .add_enabled(
                !added && !busy,
                egui::Button::new(if added { "Added to the project" } else { "Add to project" }),
            )
            .on_hover_text("Store it as a rollout (with its targets) so it can be annotated")
            .clicked()
        {
            let root = ws.root_buf();
            let ctx = ui.ctx().clone();
            self.add_job = Some(Promise::spawn_thread("fpl-steer-add", move || {
                let out = add_rollout(&root, &ep);
                ctx.request_repaint();
                out
            }));
        }
    }
}
