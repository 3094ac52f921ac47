//! Reward-model training speed on synthetic data of the benchmark's shapes (`fpl bench reward`:
//! Bimodal Square tokens of 47 values, about 30 to 70 tokens per episode at stride 4, text
//! conditioning with 384-D embeddings, d_model 64, 2 layers, 4 heads, batch 16 comparisons), for
//! profiling the training step without the simulator:
//! `cargo run --release -p fpl-core --no-default-features --example reward_train_speed -- [steps]`.

use std::collections::BTreeMap;

use fpl_core::reward::{
    Comparison, CondKey, Conditioning, NetConfig, PackedBatch, RewardConfig, RewardModel, RewardTrainer, Sequences,
    TextTable,
};

fn main() -> fpl_core::Result<()> {
    let steps: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let (obs_dim, text_dim, episodes) = (23, 384, 200);
    let mut rng = fpl_core::rng::Rng::new(1);
    let mut seqs =
        Sequences { stride: 4, obs_dim, mean: vec![0.0; obs_dim], std: vec![1.0; obs_dim], tokens: BTreeMap::new() };
    let width = seqs.width();
    for e in 0..episodes {
        let len = 30 + rng.below(41);
        seqs.tokens.insert(format!("e{e}"), (0..len * width).map(|_| rng.normal() as f32).collect());
    }
    let axes = ["right peg", "how quickly it finishes"];
    let mut text = TextTable::new();
    for a in axes {
        text.insert(a.into(), (0..text_dim).map(|_| rng.normal() as f32 / 20.0).collect());
    }
    let comps: Vec<Comparison> = (0..16 * 8)
        .map(|i| Comparison {
            pair: i,
            winner: format!("e{}", rng.below(episodes)),
            loser: format!("e{}", rng.below(episodes)),
            cond: CondKey::Text(axes[i % 2].into()),
            axis: Some(i % 2),
            tie: false,
            marks: Vec::new(),
        })
        .collect();
    let net = NetConfig {
        obs_dim: width,
        d_model: 64,
        n_layers: 2,
        n_heads: 4,
        d_ff: 128,
        conditioning: Conditioning::Text,
        n_axes: 2,
        text_dim,
        window: None,
        position: fpl_core::reward::Position::Sinusoid,
        axis_token: false,
    };
    let config = RewardConfig {
        net,
        stride: 4,
        axes: axes.iter().map(|a| (*a).to_owned()).collect(),
        obs_mean: vec![0.0; obs_dim],
        obs_std: vec![1.0; obs_dim],
        axis_embeddings: axes.iter().map(|a| text[*a].clone()).collect(),
    };
    let model = RewardModel::new(config, 0)?;
    let batches = comps
        .chunks(16)
        .map(|c| PackedBatch::new(&model.config, &seqs, &c.iter().collect::<Vec<_>>(), &text))
        .collect::<fpl_core::Result<Vec<_>>>()?;
    let mut trainer = RewardTrainer::new(&model, 0.1);
    let mut last = 0.0;
    let t0 = std::time::Instant::now();
    for s in 0..steps {
        let (loss, grads) = trainer.loss_and_grads(&batches[s % batches.len()])?;
        trainer.step(&grads, 2e-3);
        last = loss;
    }
    let secs = t0.elapsed().as_secs_f64();
    eprintln!("{steps} steps in {secs:.2} s = {:.1} steps/s (last loss {last:.4})", steps as f64 / secs);
    Ok(())
}
