//! The reward model on generated episodes and oracle labels: held-out accuracy in both
//! conditioning modes, standardisation, save/load, no ripple shared by every curve, an unseen
//! phrasing, and bad input.
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use std::collections::HashMap;
use std::path::Path;

use fpl_core::axes::{EmbeddingCache, PolicyAxes};
use fpl_core::data::{PreferenceStore, Project, TaskKind};
use fpl_core::eval::periodic::shared_periodic_share;
use fpl_core::reward::{self, CondKey, Conditioning, RewardOptions, Sequences, accuracy, build_labels};

fn labelled_project(dir: &Path, task: TaskKind, n_demos: usize, n_pairs: usize) -> (Project, EmbeddingCache) {
    fpl_tests::labelled_project(dir, task, n_demos, n_pairs, &["quickness", "speed"]).unwrap()
}

fn axis_index(stats: &fpl_core::reward::RewardStats, l: &PolicyAxes, phrasing: &str) -> usize {
    let i = l.axis_of(phrasing).unwrap();
    assert_eq!(stats.axes[i], l.axes[i].name);
    i
}

#[test]
fn square_reward_ranks_held_out_pairs_in_text_and_heads_mode() {
    let dir = tempfile::tempdir().unwrap();
    let (project, cache) = labelled_project(dir.path(), TaskKind::BimodalSquare, 200, 100);
    let l = PolicyAxes::load(project.root()).unwrap().unwrap();
    assert_eq!(l.axes.len(), 2, "speed and peg: {l:?}");
    for mode in [Conditioning::Text, Conditioning::Heads] {
        let opts = RewardOptions { conditioning: mode, epochs: 50, stride: 8, ..RewardOptions::default() };
        let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
        assert_eq!((trained.stats.n_train_pairs, trained.stats.n_val_pairs), (50, 50), "paper-sized split");
        for (name, acc) in trained.stats.axes.iter().zip(&trained.stats.val_acc) {
            let acc = acc.unwrap();
            assert!(acc >= 0.9, "{mode:?}: held-out accuracy on '{name}' is {acc:.3}");
        }

        let loaded = reward::load(&project, Some(&trained.name)).unwrap();
        // Standardised scores have mean 0 and std 1 per axis over the project's episodes.
        for a in 0..loaded.stats.axes.len() {
            let z: Vec<f64> =
                project.episodes().iter().map(|m| f64::from(loaded.standardized(&m.id).unwrap()[a])).collect();
            let mean = z.iter().sum::<f64>() / z.len() as f64;
            let sd = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
            assert!(mean.abs() < 1e-4 && (sd - 1.0).abs() < 1e-4, "axis {a}: mean {mean}, std {sd}");
        }
        // Save/load round trip: the reloaded weights give the saved scores.
        let cfg = &loaded.model.config;
        let seqs = Sequences::load(&project, cfg.stride, Some((cfg.obs_mean.clone(), cfg.obs_std.clone()))).unwrap();
        let table = cache.map();
        let id = project.episodes()[7].id.clone();
        let (_, r) = loaded.model.curves(&seqs, &[id.as_str()], &CondKey::Axis(0), table).unwrap().pop().unwrap();
        assert!((r - loaded.scores.returns[&id][0]).abs() < 1e-5, "{r} vs saved {}", loaded.scores.returns[&id][0]);

        if mode == Conditioning::Text {
            // The speed axis's curves follow each episode, not a ripple they all share (the
            // sinusoidal position code's fast channels put one into every curve, in phase).
            let speed = axis_index(&loaded.stats, &l, "speed");
            let ids: Vec<&str> = project.episodes().iter().map(|m| m.id.as_str()).collect();
            let curves = loaded.model.curves(&seqs, &ids, &CondKey::Axis(speed), table).unwrap();
            let share = shared_periodic_share(curves.iter().map(|(g, _)| g.as_slice()), cfg.stride).unwrap();
            assert!(share < 0.10, "speed axis: {:.1}% of its power is a ripple every episode shares", 100.0 * share);
        }

        if mode == Conditioning::Text {
            // A phrasing never seen in training ranks the held-out speed pairs about as well.
            let store = PreferenceStore::open(&project.prefs_path()).unwrap();
            let labels = build_labels(&store.active_pairs(), &l, false, opts.ties, opts.seed).unwrap();
            let speed = axis_index(&loaded.stats, &l, "speed");
            let trained_texts: Vec<_> = labels.val.iter().filter(|c| c.axis == Some(speed)).cloned().collect();
            let as_quickness: Vec<_> = trained_texts
                .iter()
                .cloned()
                .map(|mut c| {
                    c.cond = CondKey::Text("quickness".into());
                    c
                })
                .collect();
            let k = loaded.stats.axes.len();
            let acc_trained = accuracy(&loaded.model, &seqs, &trained_texts, k, table).unwrap()[speed].unwrap();
            let acc_new = accuracy(&loaded.model, &seqs, &as_quickness, k, table).unwrap()[speed].unwrap();
            assert!(acc_new >= acc_trained - 0.10, "'quickness' {acc_new:.3} vs trained phrasings {acc_trained:.3}");
        }
    }

    // Equal verdicts as ties. About half the pairs have the same peg, and dropped they leave the
    // peg axis only cross-peg pairs, in which the right-peg episode is also the slower one: the
    // peg score takes on some of the speed. Trained on as ties, it follows the true peg closer.
    let peg = 1 - l.axis_of("speed").unwrap();
    let true_peg: Vec<f64> = project.episodes().iter().map(|m| fpl_core::oracle::axis_values(m)[1]).collect();
    let peg_corr = |name: &str| {
        let loaded = reward::load(&project, Some(name)).unwrap();
        let z: Vec<f64> =
            project.episodes().iter().map(|m| f64::from(loaded.standardized(&m.id).unwrap()[peg])).collect();
        fpl_core::eval::experiment::correlation(&z, &true_peg)
    };
    let opts =
        RewardOptions { epochs: 50, stride: 8, ties: true, name: Some("ties".into()), ..RewardOptions::default() };
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
    assert!(trained.stats.ties && trained.labels_train > 0);
    let (dropped, ties) = (peg_corr("reward-text-s0"), peg_corr("ties"));
    assert!(ties > dropped && ties >= 0.95, "peg score vs true peg: {ties:.3} with ties, {dropped:.3} without");
}

#[test]
fn rearrangement_reward_ranks_held_out_pairs_on_five_axes() {
    let dir = tempfile::tempdir().unwrap();
    let (project, cache) = labelled_project(dir.path(), TaskKind::ObjectRearrangement, 300, 70);
    let l = PolicyAxes::load(project.root()).unwrap().unwrap();
    assert_eq!(l.axes.len(), 5, "{l:?}");
    let opts = RewardOptions { epochs: 80, ..RewardOptions::default() };
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
    let accs: Vec<f32> = trained.stats.val_acc.iter().map(|a| a.unwrap()).collect();
    let mean = accs.iter().sum::<f32>() / accs.len() as f32;
    assert!(mean >= 0.85, "mean held-out accuracy {mean:.3} over {:?}: {accs:?}", trained.stats.axes);
}

#[test]
fn bad_models_and_label_sets_are_refused_with_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let (project, cache) = labelled_project(dir.path(), TaskKind::BimodalSquare, 12, 10);
    let opts = RewardOptions { epochs: 2, stride: 16, ..RewardOptions::default() };
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();

    let weights = trained.dir.join("model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let err = reward::load(&project, None).err().unwrap().to_string();
    assert!(err.contains("model.safetensors"), "{err}");
    std::fs::write(&weights, &bytes).unwrap();

    let config_path = trained.dir.join("config.json");
    let config = std::fs::read_to_string(&config_path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&config).unwrap();
    v["obs_mean"] = serde_json::json!(vec![0.0; 29]);
    v["obs_std"] = serde_json::json!(vec![1.0; 29]);
    std::fs::write(&config_path, v.to_string()).unwrap();
    let err = reward::load(&project, None).err().unwrap().to_string();
    assert!(err.contains("29-D") && err.contains("23"), "{err}");
    std::fs::write(&config_path, &config).unwrap();
    let mut l = PolicyAxes::load(project.root()).unwrap().unwrap();
    l.axes.reverse();
    l.save(project.root()).unwrap();
    let err = reward::load(&project, None).err().unwrap().to_string();
    assert!(err.contains("policy axes"), "{err}");

    let empty = tempfile::tempdir().unwrap();
    let p = Project::create(empty.path(), TaskKind::BimodalSquare).unwrap();
    PolicyAxes::default().save(empty.path()).unwrap();
    let err = reward::train_project(&p, &opts, &HashMap::new(), &mut |_| {}).err().unwrap().to_string();
    assert!(err.contains("no labelled pairs"), "{err}");
}

/// Every label records the content hashes of its two episodes; once an episode is replaced by
/// other content under the same id, its labels are stale: reported and not trained on.
#[test]
fn a_label_whose_episode_changed_is_stale_and_not_trained_on() {
    let dir = tempfile::tempdir().unwrap();
    let (mut project, cache) = labelled_project(dir.path(), TaskKind::BimodalSquare, 8, 10);
    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    let pairs: Vec<_> = store.active_pairs().into_iter().cloned().collect();
    assert!(pairs.iter().all(|p| p.content.len() == 2 && !project.is_stale(p)), "every label has both hashes");
    let changed = pairs[0].a.clone();
    let mut other = fpl_core::sim::generate_demos(TaskKind::BimodalSquare, 1, 99, &|_| {}).unwrap().remove(0);
    other.meta.id = changed.clone();
    project.remove_episodes(|m| m.id == changed).unwrap();
    project.add_episodes(&[other]).unwrap();
    let project = Project::open(dir.path()).unwrap();
    let stale: Vec<String> = pairs.iter().filter(|p| p.a == changed || p.b == changed).map(|p| p.id.clone()).collect();
    for p in &pairs {
        assert_eq!(project.is_stale(p), stale.contains(&p.id), "pair {} ({} vs {})", p.id, p.a, p.b);
    }
    let opts = RewardOptions { epochs: 1, stride: 16, ..RewardOptions::default() };
    let trained = reward::train_project(&project, &opts, cache.map(), &mut |_| {}).unwrap();
    assert_eq!(trained.stale, stale);
    assert_eq!(trained.stats.n_train_pairs + trained.stats.n_val_pairs, pairs.len() - stale.len());
}

/// Marks on 30% of the labels (the simulated annotator's, at the event's step +/- 3) move each
/// event axis's largest |g| onto its event in the episodes no pair holds, against the same
/// labels without marks; trained with the mark term off, the marked labels give the unmarked
/// model bit for bit.
#[test]
fn marks_on_a_third_of_the_labels_move_the_credit_onto_the_events() {
    use fpl_core::eval::chance::split_by_pairs;
    use fpl_core::eval::localization::localization_over;
    let dir = tempfile::tempdir().unwrap();
    let task = TaskKind::ObjectRearrangement;
    let (plain, cache) = labelled_project(&dir.path().join("plain"), task, 300, 70);
    let (marked, _) =
        fpl_tests::labelled_project_with_marks(&dir.path().join("marked"), task, 300, 70, &[], 0.3).unwrap();
    let settings = fpl_core::methods::task_settings(task).unwrap();
    let opts = settings.reward_options(RewardOptions { epochs: 40, stride: 8, ..RewardOptions::default() });
    let held_out_share = |project: &Project, opts: &RewardOptions| {
        let trained = reward::train_project(project, opts, cache.map(), &mut |_| {}).unwrap();
        let store = PreferenceStore::open(&project.prefs_path()).unwrap();
        let (pairs, _) = project.training_pairs(&store);
        let (_, held_out) = split_by_pairs(project.episodes(), pairs);
        let curves: HashMap<String, Vec<Vec<f32>>> = held_out
            .iter()
            .map(|m| (m.id.clone(), reward::load_curves(project.root(), &trained.name, &m.id).unwrap()))
            .collect();
        let locs = localization_over(&held_out, &trained.stats.axes, &curves, opts.stride);
        let shares: Vec<f64> = locs.iter().filter_map(|l| l.share_within(10)).collect();
        let scores = reward::load(project, Some(&trained.name)).unwrap().scores.returns;
        (shares.iter().sum::<f64>() / shares.len() as f64, shares, scores)
    };
    let store = PreferenceStore::open(&marked.prefs_path()).unwrap();
    let n_marked: usize = store.active_pairs().iter().flat_map(|p| &p.labels).filter(|l| !l.marks.is_empty()).count();
    assert!(n_marked > 40, "{n_marked} marked labels of 350");
    let (without, by_axis_without, scores_plain) = held_out_share(&plain, &opts);
    let (with, by_axis_with, _) = held_out_share(&marked, &opts);
    eprintln!(
        "held-out peaks within 10 steps: {with:.2} with marks ({by_axis_with:.2?}), {without:.2} without ({by_axis_without:.2?})"
    );
    assert!(
        with > without + 0.1,
        "held-out peaks within 10 steps: {with:.2} with marks ({by_axis_with:.2?}), {without:.2} without ({by_axis_without:.2?})"
    );
    let off = RewardOptions { mark_weight: 0.0, ..opts };
    let (_, _, scores_off) = held_out_share(&marked, &off);
    assert_eq!(scores_off, scores_plain, "with the mark term off, marks change nothing");
}
