//! The Data view's Annotators panel: labels per person and axis, labels with marks, seconds per
//! label, and on pairs
//! that several people judged, per axis the share of agreeing verdicts and Cohen's kappa. It
//! follows the store as `fpl serve` writes into it (the Data view re-reads the store when its
//! file grows).

use crate::workspace::Workspace;

pub fn annotators_ui(ui: &mut egui::Ui, ws: &Workspace) {
    let people = ws.annotators();
    if people.is_empty() {
        ui.weak("No labels yet.");
        return;
    }
    egui::Grid::new("fpl_annotators").striped(true).num_columns(6).show(ui, |ui| {
        for h in ["annotator", "pairs", "labels", "with marks", "s / label", "labels per axis"] {
            ui.strong(h);
        }
        ui.end_row();
        for p in people {
            ui.label(&p.name);
            ui.label(p.pairs.to_string());
            ui.label(p.labels.to_string());
            ui.label(p.marked.to_string());
            ui.label(format!("{:.1}", p.seconds_per_label));
            let axes: Vec<String> = p.per_axis.iter().map(|(a, n)| format!("{a} {n}")).collect();
            ui.label(axes.join(", "));
            ui.end_row();
        }
    });
    let agree = ws.agreement();
    ui.add_space(6.0);
    if agree.is_empty() {
        ui.weak("Agreement: no pair was judged along the same axis by two people (fpl serve --overlap 2 hands pairs to a second annotator).");
        return;
    }
    egui::Grid::new("fpl_agreement").striped(true).num_columns(4).show(ui, |ui| {
        for h in ["axis", "comparisons", "agreeing", "Cohen's kappa"] {
            ui.strong(h);
        }
        ui.end_row();
        for a in agree {
            ui.label(&a.axis);
            ui.label(a.comparisons.to_string());
            ui.label(format!("{:.0}%", 100.0 * a.agreeing));
            ui.label(a.kappa.map_or_else(|| "–".into(), |k| format!("{k:.2}")));
            ui.end_row();
        }
    });
}
