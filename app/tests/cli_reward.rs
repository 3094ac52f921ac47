//! `fpl reward train|score|curve|localize` end to end on a small real project.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_app::cli::args::ModeArg;
use fpl_app::cli::{annotate, axes, demos, reward};
use fpl_core::data::TaskKind;
use fpl_core::reward::RewardOptions;

/// A Bimodal Square project in `dir`: `n` demos from `demo_seed`, `pairs` oracle pairs from `label_seed`.
fn labelled(dir: &std::path::Path, n: usize, demo_seed: u64, pairs: usize, label_seed: u64) -> std::path::PathBuf {
    let root = dir.join("proj");
    demos::run(TaskKind::BimodalSquare, n, demo_seed, &root, false).unwrap();
    annotate::run(&annotate::AnnotateArgs {
        project: &root,
        pairs,
        single: false,
        mistake_rate: 0.0,
        seed: label_seed,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    })
    .unwrap();
    root
}

#[test]
fn reward_commands_train_score_and_print_curves() {
    let dir = tempfile::tempdir().unwrap();
    let root = labelled(dir.path(), 10, 5, 12, 1);
    let err = reward::train(&root, ModeArg::Text, &RewardOptions { epochs: 2, ..RewardOptions::default() })
        .unwrap_err()
        .to_string();
    assert!(err.contains("fpl axes --confirm"), "{err}");
    axes::run(&root, true, None).unwrap();
    let out = reward::train(&root, ModeArg::Text, &RewardOptions { epochs: 3, stride: 16, ..RewardOptions::default() })
        .unwrap();
    assert!(out.contains("validation accuracy per axis"), "{out}");
    let out = reward::score(&root, None).unwrap();
    assert_eq!(out.lines().count(), 4, "header lines + two axes: {out}");
    let out = reward::score(&root, Some("quickness")).unwrap();
    assert!(out.contains("'quickness'"), "{out}");
    let csv = reward::curve(&root, "demo-00003", "speed").unwrap();
    let rows: Vec<&str> = csv.lines().skip(2).collect();
    assert!(rows.len() > 10, "{csv}");
    let last: Vec<f64> = rows.last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let r: f64 = csv.lines().next().unwrap().rsplit("r = ").next().unwrap().parse().unwrap();
    assert!((last[2] - r).abs() < 1e-3, "the cumulative curve ends at r: {} vs {r}", last[2]);
    // Localization: per policy axis the model's row, each matched to its event in the episodes
    // that have it (every demo of this project puts the nut on a peg and succeeds or not), and
    // beside it the timing-only and uniform chance rows; on all episodes, then the held-out ones.
    let model = fpl_core::reward::folder::current_model(&root).unwrap();
    let out = reward::localize(&root, None, None, false).unwrap();
    let (all, held_out) = out.split_once("## held-out").unwrap();
    let rows: Vec<Vec<&str>> = all
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| axis"))
        .map(|l| l.split(" | ").collect())
        .collect();
    assert_eq!(rows.len(), 2 * 3, "{out}");
    let of = |name: &str| rows.iter().filter(|r| r[1].starts_with(name)).count();
    assert_eq!((of(&model), of("timing-only"), of("uniform chance")), (2, 2, 2), "{out}");
    let peg = rows.iter().find(|r| r[1] == model && r[2] == "on peg").expect("a peg axis matched to the on-peg event");
    assert!(peg[3].parse::<usize>().unwrap() > 0, "{out}");
    assert!(peg[4].ends_with('%'), "{out}");
    assert!(held_out.contains("episodes in no training pair)"), "{out}");
    assert!(out.contains("Offsets (peak step - event step)"), "{out}");
    // The same as JSON, and compared with a model (here the same one, by name): the comparison
    // measures the other model's curves against the same events, so it matches exactly.
    let j: serde_json::Value =
        serde_json::from_str(&reward::localize(&root, None, Some(&model), true).unwrap()).unwrap();
    let axes = j["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 2, "{j}");
    let peg = axes.iter().find(|a| a["event"] == "on peg").unwrap();
    let share = peg["mean_event_share"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share), "{j}");
    assert_eq!(peg["offsets"].as_array().unwrap().len(), peg["episodes"].as_u64().unwrap() as usize);
    assert_eq!(j["compare"]["axes"], j["axes"], "{j}");
    // The chance levels and the held-out episodes, one row per axis each.
    for rows in [&j["timing_only"], &j["uniform"], &j["held_out"], &j["held_out"]["uniform"]] {
        assert_eq!(rows["axes"].as_array().unwrap().len(), 2, "{j}");
    }
    let (n, held) = (j["episodes"].as_u64().unwrap(), j["held_out"]["episodes"].as_u64().unwrap());
    assert!(held < n && j["training_episodes"].as_u64().unwrap() + held == n, "{j}");
    let err = reward::localize(&root, None, Some("no-such-model"), false).unwrap_err().to_string();
    assert!(err.contains("no-such-model"), "{err}");
    let err = reward::curve(&root, "demo-99999", "speed").unwrap_err().to_string();
    assert!(err.contains("demo-99999"), "{err}");

    // Paraphrases: per axis the oracle's five descriptions and one of ours; the accuracy with the
    // labels' own phrasings is the model's validation accuracy (the same split, the same weights).
    let extra = vec!["speed=the robot is done in little time".to_owned()];
    let j: serde_json::Value =
        serde_json::from_str(&fpl_app::cli::paraphrase::paraphrases(&root, None, &extra, true).unwrap()).unwrap();
    let stats: fpl_core::reward::RewardStats =
        fpl_core::data::read_json(&fpl_core::reward::model_dir(&root, &model).join("stats.json"), "stats").unwrap();
    let rows = j["axes"].as_array().unwrap();
    let counts: Vec<usize> = rows.iter().map(|r| r["descriptions"].as_array().unwrap().len()).collect();
    assert_eq!(counts.iter().sum::<usize>(), 11, "five descriptions per axis and ours: {j}");
    for (a, row) in rows.iter().enumerate() {
        let trained = row["trained"].as_f64().map(|v| v as f32);
        assert_eq!(trained, stats.val_acc[a], "axis {a}: {row}");
    }
    // The reward figure: a PNG of the first episode with a placement, this model above and below.
    let png = dir.path().join("figure.png");
    let out = fpl_app::cli::reward_figure::figure(&root, None, &model, None, &png).unwrap();
    assert!(out.contains("events"), "{out}");
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (1100, 720));
    let err = fpl_app::cli::reward_figure::figure(&root, None, &model, Some("demo-99999"), &png).unwrap_err();
    assert!(err.to_string().contains("demo-99999"), "{err}");
    let err = fpl_app::cli::paraphrase::paraphrases(&root, None, &["colour=it is red".to_owned()], false)
        .unwrap_err()
        .to_string();
    assert!(err.contains("'colour' is no policy axis"), "{err}");
}

/// A reward model trained on oracle labels ranks the held-out pairs (the validation split, never
/// trained on) on the peg axis: the nut's peg is in every final state, so a model that learned
/// anything gets it right; an untrained one is at chance.
#[test]
fn a_trained_reward_ranks_held_out_pairs_on_the_peg_axis() {
    let dir = tempfile::tempdir().unwrap();
    let root = labelled(dir.path(), 40, 3, 40, 2);
    axes::run(&root, true, None).unwrap();
    let out = reward::train(&root, ModeArg::Text, &RewardOptions { epochs: 30, stride: 8, ..RewardOptions::default() })
        .unwrap();
    let acc = |axis: &str| -> f64 {
        let line = out.lines().find(|l| l.trim_start().starts_with(axis)).unwrap_or_else(|| panic!("{out}"));
        line.split_whitespace().last().unwrap().parse().unwrap()
    };
    assert!(acc("right peg") >= 0.85, "held-out accuracy on the peg axis:\n{out}");
}

/// `refit`: after the split run has chosen the epoch count, the saved weights are trained again
/// from the same start on every pair for that many epochs; the reported validation accuracy is the
/// split run's (the same as without refit), and the saved scores are the refit's.
#[test]
fn refit_trains_again_on_every_pair_for_the_chosen_epochs() {
    let dir = tempfile::tempdir().unwrap();
    let root = labelled(dir.path(), 24, 3, 20, 2);
    axes::run(&root, true, None).unwrap();
    let opts = RewardOptions { epochs: 8, stride: 16, ..RewardOptions::default() };
    let split =
        reward::train(&root, ModeArg::Text, &RewardOptions { name: Some("split".into()), ..opts.clone() }).unwrap();
    let refit = reward::train(&root, ModeArg::Text, &RewardOptions { name: Some("refit".into()), refit: true, ..opts })
        .unwrap();
    let best =
        |out: &str| out.lines().find(|l| l.starts_with("best epoch")).unwrap_or_else(|| panic!("{out}")).to_owned();
    assert_eq!(best(&split), best(&refit), "the same split run chooses the epochs");
    let epochs: usize = best(&split).split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!(refit.contains(&format!("refitted on all 20 pairs for {epochs} epochs")), "{refit}");
    assert!(!split.contains("refitted"), "{split}");
    let read = |name: &str, file: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(root.join("models").join(name).join(file)).unwrap()).unwrap()
    };
    assert_eq!(
        (read("split", "stats.json")["refit"].clone(), read("refit", "stats.json")["refit"].clone()),
        (false.into(), true.into())
    );
    assert_eq!(read("split", "stats.json")["val_acc"], read("refit", "stats.json")["val_acc"]);
    assert_ne!(
        read("split", "scores.json")["returns"],
        read("refit", "scores.json")["returns"],
        "the refit's weights are saved"
    );
}
