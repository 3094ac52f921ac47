//! Tests of `step`: kept in their own file, beside the module they test.

use std::collections::BTreeMap;

use super::{PackedBatch, RewardTrainer, bt_loss, head_values};
use crate::reward::data::{Comparison, CondKey, Sequences, TextTable};
use crate::reward::model::{RewardConfig, RewardModel};
use crate::reward::net::{Conditioning, NetConfig, Position};
use crate::rng::Rng;

/// A small model and random sequences of different lengths, enough rows for several parts.
fn setup(conditioning: Conditioning) -> (RewardModel, Sequences, TextTable) {
    setup_net(conditioning, Position::Sinusoid, true)
}

fn setup_net(conditioning: Conditioning, position: Position, axis_token: bool) -> (RewardModel, Sequences, TextTable) {
    let (obs_dim, text_dim) = (3, 6);
    let mut seqs =
        Sequences { stride: 1, obs_dim, mean: vec![0.0; obs_dim], std: vec![1.0; obs_dim], tokens: BTreeMap::new() };
    let width = seqs.width();
    let mut rng = Rng::derive(7, 1);
    for i in 0..12 {
        let len = 1 + rng.below(90);
        let v: Vec<f32> = (0..len * width).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        seqs.tokens.insert(format!("e{i}"), v);
    }
    let mut text = TextTable::new();
    for t in ["fast", "gentle"] {
        let e: Vec<f32> = (0..text_dim).map(|_| rng.uniform(-0.5, 0.5) as f32).collect();
        text.insert(t.to_owned(), e);
    }
    let net = NetConfig {
        obs_dim: width,
        d_model: 8,
        n_layers: 2,
        n_heads: 2,
        d_ff: 12,
        conditioning,
        n_axes: 2,
        text_dim,
        window: None,
        position,
        axis_token,
    };
    let cfg = RewardConfig {
        net,
        stride: 1,
        axes: vec!["fast".into(), "gentle".into()],
        obs_mean: vec![0.0; obs_dim],
        obs_std: vec![1.0; obs_dim],
        axis_embeddings: vec![text["fast"].clone(), text["gentle"].clone()],
    };
    (RewardModel::new(cfg, 3).unwrap(), seqs, text)
}

fn comparisons(conditioning: Conditioning) -> Vec<Comparison> {
    let cond = |k: usize| match conditioning {
        Conditioning::Text => CondKey::Text(["fast", "gentle"][k].into()),
        Conditioning::Heads => CondKey::Axis(k),
    };
    (0..12)
        .map(|i| Comparison {
            pair: i,
            winner: format!("e{i}"),
            loser: format!("e{}", (i * 5 + 3) % 12),
            cond: cond(i % 2),
            axis: Some(i % 2),
            tie: i % 4 == 1,
            marks: Vec::new(),
        })
        .collect()
}

/// How much `g` wiggles: the sum of its second differences over the sum of its values
/// (0 for a straight line; about 1 for the sinusoids' ripple here, 0.05 for the slow code).
fn roughness(g: &[f32]) -> f32 {
    let bend: f32 = g.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).sum();
    bend / g.iter().map(|v| v.abs()).sum::<f32>().max(1e-12)
}

/// An episode whose tokens never change, scored by an untrained model: under each task's
/// default code g is smooth (after the first few tokens, where attention still spreads over
/// a short prefix); under the transformer's usual sinusoids it carries their ripple (a period
/// of about 6 tokens), which is what the check guards against.
#[test]
fn an_episode_that_does_not_change_gets_a_smooth_g() {
    use crate::data::TaskKind;
    let tasks = [TaskKind::BimodalSquare, TaskKind::ObjectRearrangement, TaskKind::Dataset];
    let mut nets: Vec<(String, Position, bool, bool)> = tasks
        .into_iter()
        .map(|t| {
            let r = crate::methods::task_settings(t).unwrap().reward;
            (t.name().to_owned(), r.position, r.axis_token, true)
        })
        .collect();
    nets.push(("the usual sinusoids".into(), Position::Sinusoid, true, false));
    for (what, position, axis_token, smooth) in nets {
        let (model, mut seqs, text) = setup_net(Conditioning::Text, position, axis_token);
        let token: Vec<f32> = (0..seqs.width()).map(|i| 0.3 - 0.1 * i as f32).collect();
        seqs.tokens.insert("still".into(), token.repeat(100));
        let cond = CondKey::Text("fast".into());
        let phi = head_values(&model, &seqs, &[("still", &cond)], &text).unwrap().remove(0);
        let g: Vec<f32> = phi.windows(2).skip(5).map(|w| w[1] - w[0]).collect();
        let r = roughness(&g);
        if smooth {
            assert!(r < 0.15, "{what} ({position:?}, axis token {axis_token}): g wiggles (roughness {r}): {g:?}");
        } else {
            assert!(r > 0.5, "{what}: the ripple this test guards against is gone? roughness {r}");
        }
    }
}

/// The mark term on two items by hand: increments of [0, 2, 1, 3] are g = 2, -1, 2; tokens
/// 1..=2 hold S_w = 3 with a net W = 1, the rest O = 2, so D = 2 + 6 - 1 = 7 and the term is
/// ln(7 / 3) (eps aside). dL/dg_t = (2 sign(g_t) - sign(W)) / D - sign(g_t) / S_w inside
/// (-4/21, -2/21), sign(g_t) / D outside (3/21), chained to phi (dphi_t += d_t,
/// dphi_(t-1) -= d_t): 4/21, -2/21, -5/21, 3/21. The second item is unmarked and gets nothing.
#[test]
fn mark_term_value_and_gradient() {
    let phi = [0.0, 2.0, 1.0, 3.0, 7.0, 7.5];
    let mut dphi = vec![0f32; 6];
    let loss = super::mark_term(&phi, &[4, 2], &[(0, 1, 2)], 1.0, &mut dphi);
    assert!((loss - (7f32 / 3.0).ln()).abs() < 1e-3, "{loss}");
    let want = [4.0 / 21.0, -2.0 / 21.0, -5.0 / 21.0, 3.0 / 21.0, 0.0, 0.0];
    for (g, w) in dphi.iter().zip(want) {
        assert!((g - w).abs() < 1e-3, "{dphi:?} vs {want:?}");
    }
}

/// The training step's gradient (with and without marks) against central differences of its loss, on the read-out bias and a few
/// other weights.
#[test]
fn step_gradients_match_finite_differences() {
    fn trainer(m: &RewardModel, marks: f32) -> RewardTrainer<'_> {
        RewardTrainer::new(m, 0.0).with_marks(marks)
    }
    for marks in [0.0, 0.7] {
        let (model, seqs, text) = setup(Conditioning::Heads);
        let mut comps = comparisons(Conditioning::Heads);
        for c in comps.iter_mut().step_by(3) {
            c.marks = vec![(c.winner.clone(), 20, 20), (c.loser.clone(), 5, 12)];
        }
        let refs: Vec<&Comparison> = comps.iter().collect();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        let (_, grads) = trainer(&model, marks).loss_and_grads(&batch).unwrap();
        let mut rng = Rng::new(5);
        for _ in 0..12 {
            let t = rng.below(grads.len());
            let k = rng.below(grads[t].len());
            let loss_at = |delta: f32| {
                let mut m = model.params().clone();
                m.values_mut()[t][k] += delta;
                let mut shifted = RewardModel::new(model.config.clone(), 0).unwrap();
                shifted.set_params(&m).unwrap();
                trainer(&shifted, marks).loss_and_grads(&batch).unwrap().0
            };
            // Small enough not to cross a ReLU's kink on these sums over every step.
            let h = 1e-3;
            let fd = (loss_at(h) - loss_at(-h)) / (2.0 * h);
            let g = grads[t][k];
            assert!((fd - g).abs() < 2e-3 + 0.05 * g.abs(), "marks {marks}: weight {t}[{k}]: {g} vs {fd}");
        }
    }
}

/// Two comparisons with margins 1.0 and -0.5: L = (softplus(-1) + softplus(0.5)) / 2 and
/// dL/dr = -sigmoid(-delta) / 2 on the winner (the opposite on the loser), by hand; a tie
/// with margin 0.5: L = (softplus(-0.5) + softplus(0.5)) / 2, dL/dr = sigmoid(0.5) - 1/2.
#[test]
fn bt_loss_value_and_gradient_match_the_hand_computation() {
    let (loss, dr) = bt_loss(&[1.0, 0.0, 0.0, 0.5], &[(0, 1, 1.0), (2, 3, 1.0)]);
    let softplus = |x: f64| (1.0 + x.exp()).ln();
    let sigmoid = |x: f64| 1.0 / (1.0 + (-x).exp());
    assert!((f64::from(loss) - f64::midpoint(softplus(-1.0), softplus(0.5))).abs() < 1e-6);
    let want = [-sigmoid(-1.0) / 2.0, sigmoid(-1.0) / 2.0, -sigmoid(0.5) / 2.0, sigmoid(0.5) / 2.0];
    for (g, w) in dr.iter().zip(want) {
        assert!((f64::from(*g) - w).abs() < 1e-6, "{dr:?} vs {want:?}");
    }
    let (loss, dr) = bt_loss(&[0.5, 0.0], &[(0, 1, 0.5)]);
    assert!((f64::from(loss) - f64::midpoint(softplus(-0.5), softplus(0.5))).abs() < 1e-6);
    let g = sigmoid(0.5) - 0.5;
    assert!((f64::from(dr[0]) - g).abs() < 1e-6 && (f64::from(dr[1]) + g).abs() < 1e-6, "{dr:?}");
    // An equal pair at equal returns is at the tie's optimum.
    assert!(bt_loss(&[0.3, 0.3], &[(0, 1, 0.5)]).1.iter().all(|g| g.abs() < 1e-7));
}

/// A batch of several parts gives the same loss and gradients, bit for bit, on 1, 2, 3, 4
/// and 8 threads, in both conditioning modes.
#[test]
fn the_result_does_not_depend_on_the_thread_count() {
    for conditioning in [Conditioning::Text, Conditioning::Heads] {
        let (model, seqs, text) = setup(conditioning);
        let comps = comparisons(conditioning);
        let refs: Vec<&Comparison> = comps.iter().collect();
        let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
        assert!(batch.parts.len() >= 3, "the batch splits into several parts");
        let trainer = RewardTrainer::new(&model, 0.1);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| trainer.loss_and_grads(&batch).unwrap())
        };
        let one = run(1);
        for threads in [2, 3, 4, 8] {
            let other = run(threads);
            assert_eq!(one.0.to_bits(), other.0.to_bits(), "{conditioning:?}: loss on {threads} threads");
            assert_eq!(one.1, other.1, "{conditioning:?}: gradients on {threads} threads");
        }
    }
}

/// The returns training reads (phi at two rows per item or at all of them, items packed into
/// parts) equal the per-step curves scoring reads, summed: phi_T - phi_1.
#[test]
fn training_returns_equal_the_scored_curves() {
    let (model, seqs, text) = setup(Conditioning::Text);
    let comps = comparisons(Conditioning::Text);
    let refs: Vec<&Comparison> = comps.iter().collect();
    let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
    let margins = RewardTrainer::new(&model, 0.0).margins(&batch).unwrap();
    for (c, m) in comps.iter().zip(margins) {
        let curves = model.curves(&seqs, &[&c.winner, &c.loser], &c.cond, &text).unwrap();
        let phi = head_values(&model, &seqs, &[(c.winner.as_str(), &c.cond)], &text).unwrap().remove(0);
        let want = phi[phi.len() - 1] - phi[0];
        assert!((curves[0].1 - want).abs() < 1e-4, "curve sum {} vs {want}", curves[0].1);
        let d = curves[0].1 - curves[1].1;
        assert!((d - m).abs() < 1e-4, "{d} vs {m}");
    }
}

/// Steps of AdamW lower the loss of a fixed batch.
#[test]
fn adamw_steps_lower_the_loss() {
    let (model, seqs, text) = setup(Conditioning::Heads);
    let comps = comparisons(Conditioning::Heads);
    let refs: Vec<&Comparison> = comps.iter().collect();
    let batch = PackedBatch::new(&model.config, &seqs, &refs, &text).unwrap();
    let mut trainer = RewardTrainer::new(&model, 0.1);
    let first = trainer.loss_and_grads(&batch).unwrap().0;
    for _ in 0..30 {
        let (_, g) = trainer.loss_and_grads(&batch).unwrap();
        trainer.step(&g, 3e-3);
    }
    let last = trainer.loss_and_grads(&batch).unwrap().0;
    assert!(last < 0.5 * first, "loss {first} -> {last}");
}

/// A learning rate that overflows the weights in the first step: the loss that step saw was
/// finite, but no epoch's weights are kept, and training says why instead of saving NaNs.
#[test]
fn non_finite_weights_never_become_the_best_checkpoint() {
    use crate::reward::data::LabelSet;
    use crate::reward::train::{TrainSettings, train};
    let (mut model, seqs, text) = setup(Conditioning::Text);
    let comps = comparisons(Conditioning::Text);
    let labels = LabelSet { train: comps, val: Vec::new(), n_train_pairs: 12, n_val_pairs: 0, unmapped: 0, equal: 0 };
    let s = TrainSettings {
        epochs: 3,
        batch: 64,
        lr: 1e39,
        weight_decay: 0.0,
        seed: 1,
        mark_weight: 0.0,
        keep_last: false,
    };
    let before = model.params().values().to_vec();
    let err = train(&mut model, &seqs, &labels, &text, &s, &mut |_| true).unwrap_err().to_string();
    assert!(err.contains("non-finite"), "{err}");
    assert_eq!(model.params().values(), before.as_slice(), "the model keeps its weights");
}
