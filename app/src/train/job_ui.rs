//! One training job in the Train view: label, progress bar, cancel, and the live loss and
//! per-axis validation-accuracy plots; a finished job shows its report or its error.

use egui_plot::{Legend, Line, Plot};

use crate::train::{Finished, Live, TrainJob, TrainKind};

/// A live plot `w` wide over the job's planned x range, from y = 0.
fn live_plot(id: (&str, &str), w: f32, total: usize, x_label: &str) -> Plot<'static> {
    Plot::new(id)
        .height(160.0)
        .width(w)
        .include_x(0.0)
        .include_x(total as f64)
        .include_y(0.0)
        .x_axis_label(x_label.to_owned())
        .allow_scroll(false)
}

fn plots_ui(ui: &mut egui::Ui, id: &str, kind: TrainKind, live: &Live) {
    let x_label = if kind == TrainKind::Reward { "epoch" } else { "step" };
    let w = if kind == TrainKind::Reward { (ui.available_width() - 8.0) / 2.0 } else { ui.available_width() };
    ui.horizontal(|ui| {
        ui.vertical(|ui| {
            ui.set_width(w);
            ui.label("training loss");
            live_plot((id, "loss"), w, live.total, x_label)
                .show(ui, |p| p.line(Line::new("loss", live.loss.clone()).width(1.8)));
        });
        if kind == TrainKind::Reward {
            ui.vertical(|ui| {
                ui.set_width(w);
                ui.label("validation accuracy per axis");
                live_plot((id, "acc"), w, live.total, x_label).include_y(1.0).legend(Legend::default()).show(ui, |p| {
                    for (i, (axis, pts)) in live.axes.iter().zip(&live.val_acc).enumerate() {
                        let color = crate::views::axis_color(i);
                        p.line(Line::new(axis, pts.clone()).color(color).width(1.8));
                    }
                });
            });
        }
    });
}

/// A running job: progress, cancel, live plots.
pub fn running_ui(ui: &mut egui::Ui, job: &TrainJob) {
    let live = job.live();
    ui.horizontal(|ui| {
        ui.spinner();
        ui.strong(&job.label);
        let frac = if live.total > 0 { live.done as f32 / live.total as f32 } else { 0.0 };
        let unit = if job.kind == TrainKind::Reward { "epochs" } else { "steps" };
        ui.add(
            egui::ProgressBar::new(frac).desired_width(260.0).text(format!("{} / {} {unit}", live.done, live.total)),
        );
        if let Some([_, l]) = live.loss.last() {
            ui.monospace(format!("loss {l:.4}"));
        }
        if job.cancelling() {
            ui.weak("cancelling after this epoch...");
        } else if ui.button("Cancel").clicked() {
            job.cancel();
        }
    });
    plots_ui(ui, &job.label, job.kind, &live);
}

/// A finished job: its report (or error, in red) and its final plots.
pub fn finished_ui(ui: &mut egui::Ui, done: &Finished) {
    ui.horizontal_wrapped(|ui| {
        ui.strong(&done.label);
        match &done.result {
            Ok(d) => {
                ui.label(format!("done: {}", d.summary));
            }
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
        }
    });
    if !done.live.loss.is_empty() {
        ui.collapsing(format!("curves of {}", done.label), |ui| plots_ui(ui, &done.label, done.kind, &done.live));
    }
}
