//! Tests of `train`: kept in their own file, beside the module they test.

use candle_core::{Device, Tensor};
use candle_nn::{AdamW as CandleAdamW, Optimizer, ParamsAdamW};

use super::{Batch, PolicyTrainSettings, adam_settings, loss_and_grads, part_loss_and_grads, train};
use crate::data::TaskKind;
use crate::nn::{AdamSettings, AdamW, CandleParams, Params};
use crate::policy::{FlowNetConfig, FlowPolicy, Normalizer, PolicyConfig, PolicyData};
use crate::rng::Rng;

fn small_policy(cond_dim: usize) -> FlowPolicy {
    let net = FlowNetConfig {
        obs_dim: 5,
        n_obs: 2,
        action_dim: 4,
        horizon: 3,
        cond_dim,
        width: 16,
        ctx_width: 8,
        n_blocks: 2,
        time_dim: 8,
        extra_obs: 0,
        clock: false,
        grip_timer: false,
        arch: crate::policy::Arch::Mlp,
    };
    let norm = Normalizer {
        obs_mean: vec![0.0; 5],
        obs_std: vec![1.0; 5],
        act_mean: vec![0.0; 12],
        act_std: vec![1.0; 12],
        grip_offset: Some(0),
        relative_offsets: Vec::new(),
        anchors: Vec::new(),
        object_offsets: Vec::new(),
        obs_range: Vec::new(),
    };
    let config = PolicyConfig {
        net,
        norm,
        n_exec: 2,
        task: TaskKind::BimodalSquare,
        method: crate::policy::Method::Bc,
        axes: (0..cond_dim).map(|i| format!("axis {i}")).collect(),
        reward_model: None,
        temperature: 1.0,
        guidance: 1.0,
    };
    let policy = FlowPolicy::new(config, 3).unwrap();
    // Non-zero biases, so their gradients and the FiLM path are exercised.
    let mut rng = Rng::new(9);
    let mut p = (*policy.params()).clone();
    for v in p.values_mut() {
        for x in v.iter_mut() {
            *x = 0.3 * rng.normal() as f32;
        }
    }
    policy.set_params(p);
    policy
}

fn batch(rows: usize, kd: usize) -> Batch {
    let mut rng = Rng::new(5);
    let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.normal() as f32).collect() };
    let w = (0..rows).map(|r| 0.5 + r as f32 * 0.25).collect();
    Batch {
        rows,
        obs: draw(rows * 10),
        xt: draw(rows * 12),
        target: draw(rows * 12),
        t: (0..rows).map(|r| 0.05 + 0.9 * r as f32 / rows as f32).collect(),
        z: draw(rows * kd),
        w,
    }
}

fn data(policy: &FlowPolicy, n: usize, kd: usize) -> PolicyData {
    let mut rng = Rng::new(11);
    let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.normal() as f32).collect() };
    PolicyData {
        obs: draw(n * 10),
        chunks: draw(n * 12),
        cond: draw(n * kd),
        weights: (0..n).map(|i| 0.5 + (i % 7) as f32 * 0.2).collect(),
        held: vec![None; n],
        norm: policy.config.norm.clone(),
        n,
        obs_width: 10,
        frames_width: 10,
        chunk_width: 12,
        cond_dim: kd,
    }
}

/// The loss of train.rs's formulation in candle (kept as the reference), on `vars`.
fn candle_loss(policy: &FlowPolicy, vars: &CandleParams, b: &Batch, kd: usize) -> Tensor {
    let dev = Device::Cpu;
    let t = |v: &[f32], w: usize| Tensor::from_slice(v, (b.rows, w), &dev).unwrap();
    let inputs = crate::policy::FlowInputs {
        rows: b.rows,
        x: t(&b.xt, 12),
        t: t(&b.t, 1),
        obs: t(&b.obs, 10),
        z: (kd > 0).then(|| t(&b.z, kd)),
    };
    let mut ops = crate::nn::CandleOps { params: vars };
    let out = policy.net().forward(&mut ops, &inputs).unwrap();
    let wt = Tensor::from_slice(&b.w, b.rows, &dev).unwrap();
    let wsum: f32 = b.w.iter().sum();
    let per_sample = (out - t(&b.target, 12)).unwrap().sqr().unwrap().mean(1).unwrap();
    ((per_sample * wt).unwrap().sum_all().unwrap() / f64::from(wsum)).unwrap()
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// Every weight of `p`, in declaration order.
fn weights(p: &FlowPolicy) -> Vec<f32> {
    p.params().values().concat()
}

fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    let scale = b.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-6);
    let err = a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(err <= tol * scale, "{what}: max error {err} vs scale {scale}");
}

/// A run stopped midway (as a kill would stop it) continues from its last snapshot to the
/// weights and losses of a run never stopped; a snapshot written for other inputs is not used.
#[test]
fn a_stopped_run_continues_from_its_snapshot_to_the_same_weights() {
    let s = PolicyTrainSettings { steps: 90, batch: 8, warmup: 2, ..Default::default() };
    let data = data(&small_policy(2), 40, 2);
    let run = |progress: &mut dyn FnMut(&super::StepReport) -> bool, snap: Option<(&super::Snapshot, &str)>| {
        let policy = small_policy(2);
        let out = train(&policy, &data, &s, progress, snap).unwrap();
        (weights(&policy), out)
    };
    let (w0, straight) = run(&mut |_| true, None);
    let dir = tempfile::tempdir().unwrap();
    let snap = super::Snapshot { path: dir.path().join("run.snapshot"), every: 20 };
    let (_, stopped) = run(&mut |r| r.step < 50, Some((&snap, "k")));
    assert!(stopped.stopped.is_some() && snap.path.exists(), "stopped at step 50, snapshot of step 40");
    assert_eq!(crate::policy::snapshot::load(&snap.path, "k").unwrap().map(|st| st.step), Some(40));
    let (w1, resumed) = run(&mut |_| true, Some((&snap, "k")));
    assert!(w1.iter().zip(&w0).all(|(a, b)| a.to_bits() == b.to_bits()), "the same weights, bit for bit");
    assert_eq!(resumed.losses, straight.losses);
    assert!(crate::policy::snapshot::load(&snap.path, "other inputs").unwrap().is_none(), "not another run's");
    let (w2, _) = run(&mut |_| true, Some((&snap, "other inputs")));
    assert_eq!(w2, w0);
}

/// A learning rate that blows the weights up ends in an error, and the policy keeps the weights
/// it had: nothing non-finite is handed on to be saved.
#[test]
fn diverged_training_is_an_error_not_a_policy() {
    let policy = small_policy(0);
    let before = weights(&policy);
    let data = data(&policy, 40, 0);
    let s = PolicyTrainSettings { steps: 30, batch: 8, warmup: 1, lr: 1e30, hand_noise_m: 0.0, ..Default::default() };
    let err = train(&policy, &data, &s, &mut |_| true, None).unwrap_err().to_string();
    assert!(err.contains("diverged") && err.contains("nothing was saved"), "{err}");
    assert!(weights(&policy).iter().all(|v| v.is_finite()), "the weights handed back are finite");
    assert_eq!(weights(&policy), before, "the policy keeps the weights it had");
}

/// The small policy with the transformer network instead of the MLP.
fn small_transformer() -> FlowPolicy {
    let mut config = small_policy(2).config;
    config.net.arch = crate::policy::Arch::Transformer(crate::policy::TransformerConfig {
        d_model: 8,
        heads: 2,
        d_ff: 16,
        layers: 2,
    });
    FlowPolicy::new(config, 5).unwrap()
}

/// A seeded run gives the same weights, bit for bit, on 1, 2, 3 and 4 threads (a batch of
/// 300 rows: three parts, the last one short), for the MLP with the conditioning noise on,
/// and for the transformer.
#[test]
fn weights_are_bit_identical_on_any_number_of_threads() {
    for (name, make) in [("mlp", (|| small_policy(2)) as fn() -> FlowPolicy), ("transformer", small_transformer)] {
        let mut runs = Vec::new();
        for threads in [1, 2, 3, 4] {
            let policy = make();
            let data = data(&policy, 400, 2);
            let s = PolicyTrainSettings { steps: 4, batch: 300, warmup: 2, ..Default::default() };
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| train(&policy, &data, &s, &mut |_| true, None)).unwrap();
            runs.push((threads, weights(&policy)));
        }
        let first = &runs[0].1;
        assert_ne!(first, &weights(&make()), "{name}: training changed the weights");
        for (threads, w) in &runs[1..] {
            assert!(
                w.iter().zip(first).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{name}: {threads} threads differ from one"
            );
        }
    }
}

/// The transformer learns: on a small set whose chunks follow from the observations its
/// training loss falls below 40% of where it started (a network blind to them stays near 60%).
#[test]
fn the_transformer_fits_a_small_set() {
    let policy = small_transformer();
    let mut data = data(&policy, 64, 2);
    // Chunks that follow from the observation (each value one of the latest frame's), so a
    // network that reads its inputs can drive the loss far below the noise-only floor (about
    // 0.6 here: the part of a chunk that x_t alone cannot tell).
    for i in 0..data.n {
        for j in 0..12 {
            data.chunks[i * 12 + j] = data.obs[i * 10 + 5 + j % 5];
        }
    }
    let s =
        PolicyTrainSettings { steps: 800, batch: 32, warmup: 20, lr: 3e-3, hand_noise_m: 0.0, ..Default::default() };
    let out = train(&policy, &data, &s, &mut |_| true, None).unwrap();
    let (first, last) = (out.losses[0].1, out.losses[out.losses.len() - 1].1);
    assert!(last < 0.4 * first, "loss {first} -> {last}");
}

/// The parts of a batch add up to the whole batch's loss and gradients.
#[test]
fn parts_add_up_to_the_whole() {
    for kd in [0, 2] {
        let policy = small_policy(kd);
        let params = policy.params();
        let b = batch(150, kd);
        let wsum: f32 = b.w.iter().sum();
        let (l, g) = part_loss_and_grads(policy.net(), &params, &b, wsum).unwrap();
        let (lp, gp) = loss_and_grads(policy.net(), &params, b.rows, wsum, &|lo, hi| b.rows(lo, hi)).unwrap();
        assert!((l - lp).abs() <= 1e-5 * l.abs(), "{l} vs {lp}");
        for (a, x) in g.iter().zip(&gp) {
            close(x, a, 1e-4, "parts");
        }
    }
}

/// The training step computes candle's output, loss and gradients, its AdamW update is candle's `AdamW::step`, and the forward pass after the
/// step is candle's.
#[test]
fn step_matches_candle_autograd_and_adamw() {
    for kd in [0, 2] {
        let policy = small_policy(kd);
        let b = batch(7, kd);
        let mut params: Params = (*policy.params()).clone();
        let wsum: f32 = b.w.iter().sum();
        let (fl, grads) = part_loss_and_grads(policy.net(), &params, &b, wsum).unwrap();
        let vars = CandleParams::new(&params).unwrap();
        let loss = candle_loss(&policy, &vars, &b, kd);
        let cl = loss.to_scalar::<f32>().unwrap();
        assert!((fl - cl).abs() <= 1e-5 * cl.abs(), "loss {fl} vs candle {cl}");
        let store = loss.backward().unwrap();
        for ((var, ours), spec) in vars.vars().iter().zip(&grads).zip(params.specs()) {
            close(ours, &flat(store.get(var.as_tensor()).unwrap()), 1e-4, &spec.name);
        }
        // One optimiser step on both sides, then the weights agree. Adam's first step is
        // lr * g / (|g| + eps): with eps 1e-8, a gradient component near rounding noise (the
        // two sides sum in different orders) can move by a sizeable part of lr, so the
        // comparison uses eps 1, which keeps the step within lr times the gradient's error;
        // the formula compared is the same.
        let cp = ParamsAdamW { lr: 1e-2, beta1: 0.9, beta2: 0.95, eps: 1.0, weight_decay: 1e-3 };
        let mut opt = CandleAdamW::new(vars.vars().to_vec(), cp).unwrap();
        opt.step(&store).unwrap();
        let a = AdamSettings { eps: 1.0, ..adam_settings(1e-3) };
        AdamW::new(&params, a, false).step(&mut params, &grads, 1e-2, 1.0, 0.0);
        for ((var, ours), spec) in vars.vars().iter().zip(params.values()).zip(params.specs()) {
            close(ours, &flat(var.as_tensor()), 1e-5, &spec.name);
        }
        policy.set_params(params);
        let dev = Device::Cpu;
        let t = |v: &[f32], w: usize| Tensor::from_slice(v, (7, w), &dev).unwrap();
        let z = (kd > 0).then(|| t(&b.z, kd));
        let reference = flat(&policy.output(&t(&b.xt, 12), &t(&b.t, 1), &t(&b.obs, 10), z.as_ref()).unwrap());
        let ours: Vec<f32> = (0..7)
            .flat_map(|r| {
                let row = |v: &[f32], w: usize| v[r * w..(r + 1) * w].to_vec();
                policy.output_fast(&row(&b.xt, 12), b.t[r], &row(&b.obs, 10), &row(&b.z, kd)).unwrap()
            })
            .collect();
        close(&ours, &reference, 1e-5, "output after one step");
    }
}

/// The sampler counts the chunks it draws and those that reach the sampling bound: an output
/// layer whose bias is far off every trained value saturates every chunk, a zero output layer
/// (action prediction 0) none.
#[test]
fn saturated_chunks_are_counted() {
    let policy = small_policy(0);
    let (f0, f1) = ([0.1f32; 5], [0.2f32; 5]);
    let frames: [&[f32]; 2] = [&f0, &f1];
    let mut rng = Rng::new(4);
    let out = policy.net().mlp().unwrap().layers().out;
    let set_out = |w: f32, b: f32| {
        let mut p = (*policy.params()).clone();
        p.get_mut(out.w).fill(w);
        p.get_mut(out.b).fill(b);
        policy.set_params(p);
    };
    set_out(0.0, 1e3);
    for _ in 0..3 {
        policy.sample_chunk(&frames, 0, &[], &mut rng).unwrap();
    }
    assert_eq!(policy.chunk_counts(), (3, 3));
    set_out(0.0, 0.0);
    for _ in 0..2 {
        policy.sample_chunk(&frames, 0, &[], &mut rng).unwrap();
    }
    assert_eq!(policy.chunk_counts(), (5, 3));
}

/// The sampling temperature scales the starting noise: near 0 every draw gives the same
/// chunk, at 1 draws differ; a policy saved before the field samples at 1, and a temperature
/// out of range is refused.
#[test]
fn the_temperature_scales_the_sampling_noise() {
    let mut policy = small_policy(0);
    let (f0, f1) = ([0.1f32; 5], [0.2f32; 5]);
    let frames: [&[f32]; 2] = [&f0, &f1];
    let spread = |policy: &FlowPolicy| {
        let mut rng = Rng::new(8);
        let draws: Vec<Vec<[f32; 4]>> =
            (0..12).map(|_| policy.sample_chunk(&frames, 0, &[], &mut rng).unwrap()).collect();
        let first = draws[0].as_flattened();
        draws[1..]
            .iter()
            .map(|d| d.as_flattened().iter().zip(first).map(|(a, b)| (a - b).abs()).sum::<f32>())
            .sum::<f32>()
    };
    assert_eq!(policy.config.temperature.to_bits(), 1f32.to_bits());
    let at_one = spread(&policy);
    policy.config.temperature = 0.01;
    let near_zero = spread(&policy);
    assert!(at_one > 0.0 && near_zero < 0.05 * at_one, "spread {near_zero} at 0.01, {at_one} at 1");
    let mut old = serde_json::to_value(&policy.config).unwrap();
    old.as_object_mut().unwrap().remove("temperature");
    let old: PolicyConfig = serde_json::from_value(old).unwrap();
    assert_eq!(old.temperature.to_bits(), 1f32.to_bits());
    policy.config.temperature = 9.0;
    let err = policy.config.check().unwrap_err().to_string();
    assert!(err.contains("temperature 9"), "{err}");
}

/// Guidance follows the output at the conditioning's mean plus w times the target's change
/// to it: with every value guided (absolute actions), at w = 0 a target samples what the mean
/// samples; with actions relative to the grip point only the hand's three position values
/// are guided, so at w = 0 the gripper's command still follows the target; at 2 the chunk
/// differs from the target's alone. A policy saved before the field reads 1, and a weight out
/// of range is refused.
#[test]
#[allow(clippy::float_cmp, reason = "the same inputs must give bit-identical actions")]
fn guidance_extrapolates_from_the_conditionings_mean() {
    let mut policy = small_policy(2);
    let (f0, f1) = ([0.1f32; 5], [0.2f32; 5]);
    let frames: [&[f32]; 2] = [&f0, &f1];
    let draw = |policy: &FlowPolicy, z: &[f32]| policy.sample_chunk(&frames, 0, z, &mut Rng::new(8)).unwrap();
    let (target, mean) = ([1.5f32, -1.0], [0.0f32; 2]);
    assert_eq!(policy.config.guidance.to_bits(), 1f32.to_bits());
    let (x, obs) = ([0.3f32; 12], [0.2f32; 10]);
    let both = policy.outputs_fast(&x, 0.4, &obs, &[&target, &mean]).unwrap();
    let one_by_one =
        [policy.output_fast(&x, 0.4, &obs, &target).unwrap(), policy.output_fast(&x, 0.4, &obs, &mean).unwrap()];
    assert_eq!(both, one_by_one.concat(), "the guided sampler's two-row pass equals two one-row passes");
    let guided = policy.config.norm.guided_values(4);
    assert_eq!((0..8).map(&guided).collect::<Vec<_>>(), [true, true, true, false, true, true, true, false]);
    let plain = draw(&policy, &target);
    let at_mean = draw(&policy, &mean);
    assert_ne!(plain, at_mean, "the conditioning must change the chunk");
    policy.config.guidance = 0.0;
    assert_ne!(draw(&policy, &target), at_mean, "the gripper's command follows the target");
    policy.config.norm.grip_offset = None;
    assert!((0..8).all(policy.config.norm.guided_values(4)));
    assert_eq!(draw(&policy, &target), draw(&policy, &mean), "absolute actions: every value is guided");
    policy.config.norm.grip_offset = Some(0);
    policy.config.guidance = 2.0;
    let guided = draw(&policy, &target);
    assert_ne!(guided, plain);
    assert_eq!(draw(&policy, &mean), at_mean, "at the mean guidance changes nothing");
    // The same guidance given per call (the Steer view's live control) samples the same chunk,
    // and a controller's set_sampling takes effect (or is refused out of range).
    policy.config.guidance = 1.0;
    let live = crate::policy::Sampling { temperature: policy.config.temperature, guidance: 2.0 };
    assert_eq!(policy.sample_chunk_with(&frames, 0, &target, live, &mut Rng::new(8)).unwrap(), guided);
    let t = crate::policy::Target { values: target.to_vec() };
    let first_action = |s: Option<crate::policy::Sampling>| {
        let mut c = crate::eval::PolicyController::new(&policy, &t, 3).unwrap();
        if let Some(s) = s {
            c.set_sampling(s).unwrap();
        }
        c.act(&f1).unwrap()
    };
    assert_eq!(first_action(None), first_action(Some(policy.sampling())));
    assert_ne!(first_action(None), first_action(Some(live)), "guidance 2 changes the controller's chunk");
    let mut c = crate::eval::PolicyController::new(&policy, &t, 3).unwrap();
    let bad = crate::policy::Sampling { temperature: 0.0, guidance: 1.0 };
    assert!(c.set_sampling(bad).unwrap_err().to_string().contains("temperature 0"));
    assert_eq!(c.sampling(), policy.sampling(), "a refused setting changes nothing");
    policy.config.guidance = 2.0;
    let mut old = serde_json::to_value(&policy.config).unwrap();
    old.as_object_mut().unwrap().remove("guidance");
    let old: PolicyConfig = serde_json::from_value(old).unwrap();
    assert_eq!(old.guidance.to_bits(), 1f32.to_bits());
    policy.config.guidance = -1.0;
    let err = policy.config.check().unwrap_err().to_string();
    assert!(err.contains("guidance -1"), "{err}");
}
