//! Policy training speed on synthetic data of the benchmark's shapes (Bimodal Square: 23-D
//! observations plus 4 anchor values, 2 frames, chunk 16 x 4, 2 conditioning axes, batch 256,
//! the default network), for profiling `policy::train` without the simulator:
//! `cargo run --release -p fpl-core --example policy_train_speed -- [steps]`.

use fpl_core::data::TaskKind;
use fpl_core::policy::{Anchor, FlowNetConfig, FlowPolicy, Normalizer, PolicyConfig, PolicyData, PolicyOptions, train};

fn main() -> fpl_core::Result<()> {
    let steps: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let (obs_dim, extra, n_obs, act, horizon, k) = (23, 4, 2, 4, 16, 2);
    let n = 20_000;
    let frame = obs_dim + extra;
    let ow = frame * n_obs;
    let cw = act * horizon;
    let mut rng = fpl_core::rng::Rng::new(1);
    let mut draw = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.normal() as f32).collect() };
    let norm = Normalizer {
        obs_mean: vec![0.0; frame],
        obs_std: vec![1.0; frame],
        act_mean: vec![0.0; cw],
        act_std: vec![1.0; cw],
        grip_offset: Some(14),
        relative_offsets: vec![7],
        anchors: vec![Anchor { offset: 0, xy: [0.23, 0.1] }, Anchor { offset: 0, xy: [0.23, -0.1] }],
        object_offsets: vec![0],
        obs_range: Vec::new(),
    };
    let data = PolicyData {
        obs: draw(n * ow),
        chunks: draw(n * cw),
        cond: draw(n * k),
        weights: vec![1.0; n],
        held: (0..n).map(|i| (i % 2 == 0).then_some(0)).collect(),
        norm: norm.clone(),
        n,
        obs_width: ow,
        frames_width: ow,
        chunk_width: cw,
        cond_dim: k,
    };
    let opts = PolicyOptions::default();
    let config = PolicyConfig {
        net: FlowNetConfig {
            obs_dim,
            n_obs,
            action_dim: act,
            horizon,
            cond_dim: k,
            width: opts.width,
            ctx_width: opts.ctx_width,
            n_blocks: opts.n_blocks,
            time_dim: 32,
            extra_obs: extra,
            clock: false,
            grip_timer: false,
            arch: opts.arch.clone(),
        },
        norm,
        n_exec: 8,
        task: TaskKind::BimodalSquare,
        method: fpl_core::methods::Method::Fpl,
        axes: vec!["a".into(), "b".into()],
        reward_model: None,
        temperature: opts.temperature,
        guidance: opts.guidance,
    };
    let policy = FlowPolicy::new(config, 0)?;
    let mut s = opts.train.clone();
    s.steps = steps;
    let t0 = std::time::Instant::now();
    let out = train(&policy, &data, &s, &mut |_| true, None)?;
    let secs = t0.elapsed().as_secs_f64();
    let last = out.losses.last().map_or(f32::NAN, |l| l.1);
    eprintln!("{steps} steps in {secs:.2} s = {:.1} steps/s (last loss {last:.4})", steps as f64 / secs);
    Ok(())
}
