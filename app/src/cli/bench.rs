//! `fpl bench sim`: environment steps per second against a bare `mj_step` loop on the same model,
//! in the same run, and the wall time of generating demos.

use std::time::Instant;

use fpl_core::data::TaskKind;
use fpl_core::sim::{generate_demos, make_task, world::SUBSTEPS};

/// Runs the simulator benchmark and returns a Markdown report.
pub fn sim(kind: TaskKind, control_steps: usize, demos: usize, repeats: usize) -> anyhow::Result<String> {
    let mut task = make_task(kind)?;
    let action = {
        let h = task.hand_pos();
        [h[0] as f32 + 0.05, h[1] as f32, h[2] as f32 - 0.05, -1.0]
    };
    let mut env_rates = Vec::new();
    let mut bare_rates = Vec::new();
    for r in 0..repeats {
        task.reset(r as u64);
        let t0 = Instant::now();
        for _ in 0..control_steps {
            if task.step(&action).done {
                task.reset(r as u64);
            }
        }
        env_rates.push(control_steps as f64 / t0.elapsed().as_secs_f64());

        task.reset(r as u64);
        let world = task.world_mut();
        let physics_steps = control_steps * SUBSTEPS;
        let t0 = Instant::now();
        for _ in 0..physics_steps {
            world.step_physics_once();
        }
        bare_rates.push(control_steps as f64 / t0.elapsed().as_secs_f64());
    }
    let (env, env_spread) = median_spread(&mut env_rates);
    let (bare, bare_spread) = median_spread(&mut bare_rates);
    let mut out = format!("### Simulator: {kind}\n\n");
    out += "| figure | median | spread (min..max) |\n|---|---|---|\n";
    out += &format!(
        "| env control steps/s (`Task::step`, {SUBSTEPS} physics steps each) | {env:.0} | {:.0}..{:.0} |\n",
        env_spread.0, env_spread.1
    );
    out += &format!(
        "| bare `mj_step` loop, same model, in control-step equivalents/s | {bare:.0} | {:.0}..{:.0} |\n",
        bare_spread.0, bare_spread.1
    );
    out += &format!("| ratio env / bare | {:.3} | |\n", env / bare);
    if demos > 0 {
        let t0 = Instant::now();
        let eps = generate_demos(kind, demos, 0, &|_| {})?;
        let secs = t0.elapsed().as_secs_f64();
        let steps: usize = eps.iter().map(|e| e.meta.len).sum();
        out += &format!("| generate {demos} demos (2 threads), wall s | {secs:.1} | {steps} control steps |\n");
    }
    out += &format!("\n{repeats} repeats of {control_steps} control steps each.\n");
    Ok(out)
}

fn median_spread(v: &mut [f64]) -> (f64, (f64, f64)) {
    v.sort_by(f64::total_cmp);
    let med = v.get(v.len() / 2).copied().unwrap_or(0.0);
    (med, (v.first().copied().unwrap_or(0.0), v.last().copied().unwrap_or(0.0)))
}

/// `fpl bench reward`: reward-model training and scoring speed on a generated Bimodal Square
/// project (200 demos, 100 oracle pairs), with the exact model size.
pub fn reward(epochs: usize, export: Option<&std::path::Path>) -> anyhow::Result<String> {
    use fpl_core::reward::{RewardOptions, Sequences};
    let dir = tempfile_dir()?;
    let root = dir.join("bench-reward");
    super::demos::run(TaskKind::BimodalSquare, 200, 0, &root, true)?;
    super::annotate::run(&super::annotate::AnnotateArgs {
        project: &root,
        pairs: 100,
        single: false,
        mistake_rate: 0.0,
        seed: 0,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    })?;
    super::axes::run(&root, true, None)?;
    let project = fpl_core::data::Project::open(&root)?;
    let cache = fpl_core::axes::EmbeddingCache::load(&root)?;
    let opts = RewardOptions { epochs, ..RewardOptions::default() };
    let mut epoch_secs = Vec::new();
    let mut last = Instant::now();
    let t0 = Instant::now();
    let trained = fpl_core::reward::train_project(&project, &opts, cache.map(), &mut |_| {
        epoch_secs.push(last.elapsed().as_secs_f64());
        last = Instant::now();
    })?;
    let total = t0.elapsed().as_secs_f64();
    let loaded = fpl_core::reward::load(&project, Some(&trained.name))?;
    let params = loaded.model.param_count();
    let cfg = &loaded.model.config;
    let seqs = Sequences::load(&project, cfg.stride, Some((cfg.obs_mean.clone(), cfg.obs_std.clone())))?;
    let ids: Vec<&str> = seqs.tokens.keys().map(String::as_str).collect();
    let table = cache.map();
    let t1 = Instant::now();
    for a in 0..cfg.axes.len() {
        loaded.model.curves(&seqs, &ids, &fpl_core::reward::CondKey::Axis(a), table)?;
    }
    let score_secs = t1.elapsed().as_secs_f64();
    let steps_per_epoch = trained.labels_train.div_ceil(opts.batch);
    let (med, (lo, hi)) = median_spread(&mut epoch_secs);
    let mut out = String::from("### Reward model: bimodal-square, 200 demos, 100 oracle pairs\n\n");
    out += &format!(
        "Model: text conditioning, d_model {}, {} layers, {} heads, stride {}, {params} parameters; batch {}, {} training comparisons ({steps_per_epoch} optimizer steps per epoch, validation each epoch).\n\n",
        cfg.net.d_model, cfg.net.n_layers, cfg.net.n_heads, cfg.stride, opts.batch, trained.labels_train
    );
    out += "| figure | median | spread (min..max) |\n|---|---|---|\n";
    out += &format!("| seconds per epoch (train + validate) | {med:.2} | {lo:.2}..{hi:.2} |\n");
    out += &format!("| optimizer steps/s (incl. validation time) | {:.1} | |\n", steps_per_epoch as f64 / med);
    out += &format!("| whole training, {epochs} epochs + scoring + save, s | {total:.1} | |\n");
    out += &format!(
        "| episodes scored/s (all {} axes, per-step curves) | {:.1} | {} episodes in {score_secs:.2} s |\n",
        cfg.axes.len(),
        ids.len() as f64 / score_secs,
        ids.len()
    );
    out += &format!("\nHeld-out accuracy of this run: {:?} for {:?}.\n", trained.stats.val_acc, trained.stats.axes);
    if let Some(export) = export {
        out += &reward_reference(&project, cfg, &seqs, table, &opts, export)?;
    }
    std::fs::remove_dir_all(&dir).ok();
    Ok(out)
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("fpl-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// `fpl bench policy`: policy training steps/s, chunk inference latency and evaluation
/// episodes/s on a generated Bimodal Square project (200 demos), with the default policy size,
/// conditioned on the oracle's two axes (so no reward model is needed).
pub fn policy(steps: usize, episodes: usize, export: Option<&std::path::Path>) -> anyhow::Result<String> {
    use fpl_core::policy::{self, PolicyOptions, Target};
    let dir = tempfile_dir()?;
    let root = dir.join("bench-policy");
    super::demos::run(TaskKind::BimodalSquare, 200, 0, &root, true)?;
    let project = fpl_core::data::Project::open(&root)?;
    let recipe = fpl_core::methods::oracle_recipe(&project)?;
    let mut opts = PolicyOptions::default();
    opts.train.steps = steps;
    if let Some(out) = export {
        export_policy_check(&project, &recipe, &opts, out)?;
    }
    let mut stamps = Vec::new();
    let t0 = Instant::now();
    let trained = policy::train_on(&project, &recipe, &opts, &mut |r| {
        stamps.push((r.step, t0.elapsed().as_secs_f64()));
        true
    })?;
    let total = t0.elapsed().as_secs_f64();
    let mut rates: Vec<f64> =
        stamps.windows(2).map(|w| (w[1].0 - w[0].0) as f64 / (w[1].1 - w[0].1).max(1e-9)).collect();
    let (rate, (rlo, rhi)) = median_spread(&mut rates);
    let pol = &trained.policy;
    let params = pol.param_count();
    let ep = project.load_episode(&project.episodes()[0].id)?;
    let target = Target { values: vec![1.0; pol.config.axes.len()] };
    let latency = |pol: &fpl_core::policy::FlowPolicy| -> anyhow::Result<(f64, (f64, f64))> {
        let mut rng = fpl_core::rng::Rng::new(0);
        let mut lat = Vec::new();
        let n = pol.config.net.frames_needed();
        for t in 0..300 {
            let t = t % ep.meta.len;
            let frames: Vec<&[f32]> = (0..n).map(|k| ep.obs((t + k + 1).saturating_sub(n))).collect();
            let t0 = Instant::now();
            pol.sample_chunk(&frames, t, &target.values, &mut rng)?;
            lat.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        Ok(median_spread(&mut lat[50..].to_vec()))
    };
    let (lat_med, (lat_lo, lat_hi)) = latency(pol)?;
    // Guidance runs the network on two rows per Euler step (the target and the mean).
    let guidance = fpl_core::methods::task_settings(TaskKind::BimodalSquare)?.policy.guidance;
    let mut guided = fpl_core::policy::FlowPolicy::new(pol.config.clone(), 0)?;
    guided.set_params((*pol.params()).clone());
    guided.config.guidance = guidance;
    let (glat_med, (glat_lo, glat_hi)) = latency(&guided)?;
    let t1 = Instant::now();
    let spec = fpl_core::eval::EvalSpec {
        kind: fpl_core::data::TaskKind::BimodalSquare,
        episodes,
        target: &target,
        seed_base: 0,
        prefix: "bench",
    };
    let eps = fpl_core::eval::evaluate(pol, &trained.id, &spec, &mut |_, _| {})?;
    let eval_secs = t1.elapsed().as_secs_f64();
    let eval_steps: usize = eps.iter().map(|e| e.meta.len).sum();
    let c = &pol.config.net;
    let mut out = String::from("### Policy: bimodal-square, 200 demos\n\n");
    out += &format!(
        "Model: flow-matching MLP with FiLM, width {}, {} hidden layers, context {}, {params} parameters; \
         {} obs frames, chunk {} x {} ({} executed), {} conditioning axes; batch {}, {} samples.\n\n",
        c.width,
        c.n_blocks,
        c.ctx_width,
        c.n_obs,
        c.horizon,
        c.action_dim,
        pol.config.n_exec,
        c.cond_dim,
        opts.train.batch,
        trained.training.n_samples
    );
    out += "| figure | median | spread (min..max) |\n|---|---|---|\n";
    out += &format!(
        "| training steps/s (batch {}, incl. EMA update) | {rate:.1} | {rlo:.1}..{rhi:.1} |\n",
        opts.train.batch
    );
    out += &format!("| whole training, {steps} steps + save, s | {total:.1} | |\n");
    out += &format!(
        "| chunk inference ({} Euler steps), ms | {lat_med:.2} | {lat_lo:.2}..{lat_hi:.2} |\n",
        fpl_core::policy::EULER_STEPS
    );
    out += &format!(
        "| chunk inference with guidance {guidance} (the task's; the target's and the mean's rows in one pass per Euler step), ms | {glat_med:.2} | {glat_lo:.2}..{glat_hi:.2} |\n"
    );
    out += &format!(
        "| evaluation episodes/s (policy + MuJoCo, {episodes} episodes, {eval_steps} control steps) | {:.2} | |\n",
        episodes as f64 / eval_secs
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(out)
}

/// Writes what the PyTorch reference (`benches/reference/policy_torch.py --check`) needs to
/// reproduce our training step: the initial weights of the benchmark's policy (candle names),
/// one batch of 256 real samples (x_t, t, obs, z, target, w, built as `policy::train` builds
/// them, without the hand perturbation), and our loss on it before and after one AdamW step.
fn export_policy_check(
    project: &fpl_core::data::Project,
    recipe: &fpl_core::policy::Recipe,
    opts: &fpl_core::policy::PolicyOptions,
    out: &std::path::Path,
) -> anyhow::Result<()> {
    use candle_core::{Device, Tensor};
    use fpl_core::policy::{self, FlowPolicy};
    std::fs::create_dir_all(out)?;
    let k = recipe.axes.len();
    let (data, config) = policy::prepare(project, recipe, opts)?;
    let net = config.net.clone();
    let pol = FlowPolicy::new(config, opts.train.seed)?;
    let (b, ow, cw) = (opts.train.batch, data.obs_width, data.chunk_width);
    let mut rng = fpl_core::rng::Rng::new(42);
    let (mut obs, mut xt, mut target, mut ts, mut z, mut w) = (vec![], vec![], vec![], vec![], vec![], vec![]);
    for _ in 0..b {
        let i = rng.below(data.n);
        obs.extend_from_slice(&data.obs[i * ow..(i + 1) * ow]);
        let t = policy::sample_time(&mut rng);
        ts.push(t);
        for &a in &data.chunks[i * cw..(i + 1) * cw] {
            let e = rng.normal() as f32;
            xt.push(t * e + (1.0 - t) * a);
            target.push(a);
        }
        for &c in &data.cond[i * k..(i + 1) * k] {
            z.push(c + opts.train.cond_noise * (2.0 * rng.unit() as f32 - 1.0));
        }
        w.push(data.weights[i]);
    }
    let lr = 1e-2;
    let (loss0, loss1) =
        policy::one_step_losses(&pol, [&obs, &xt, &target, &ts, &z, &w], b, lr, opts.train.weight_decay)?;
    pol.save_weights(&out.join("weights.safetensors"))?;
    let dev = Device::Cpu;
    let mut tensors = std::collections::HashMap::new();
    tensors.insert("obs".to_owned(), Tensor::from_vec(obs, (b, ow), &dev)?);
    tensors.insert("xt".to_owned(), Tensor::from_vec(xt, (b, cw), &dev)?);
    tensors.insert("target".to_owned(), Tensor::from_vec(target, (b, cw), &dev)?);
    tensors.insert("t".to_owned(), Tensor::from_vec(ts, (b, 1), &dev)?);
    if k > 0 {
        tensors.insert("z".to_owned(), Tensor::from_vec(z, (b, k), &dev)?);
    }
    tensors.insert("w".to_owned(), Tensor::from_vec(w, b, &dev)?);
    candle_core::safetensors::save(&tensors, out.join("batch.safetensors"))?;
    let params = pol.param_count();
    let expected = serde_json::json!({
        "obs_width": ow, "time_dim": net.time_dim, "cond_dim": k, "chunk_dim": cw, "width": net.width,
        "ctx_width": net.ctx_width, "n_blocks": net.n_blocks, "lr": lr, "weight_decay": opts.train.weight_decay,
        "batch": b, "samples": data.n, "params": params, "loss0": loss0, "loss1": loss1,
    });
    std::fs::write(out.join("expected.json"), serde_json::to_string_pretty(&expected)?)?;
    Ok(())
}

/// `fpl bench encoder`: all-MiniLM-L6-v2 embeddings/s on the texts of `texts` (one per line),
/// embedded in batches of `batch`, `repeats` times; the first 8 embeddings are written to `out`
/// (JSON) so a reference can check it computes the same vectors.
pub fn encoder(
    texts: &std::path::Path,
    batch: usize,
    repeats: usize,
    out: Option<&std::path::Path>,
) -> anyhow::Result<String> {
    let t_load = Instant::now();
    let enc = fpl_core::axes::TextEncoder::load_default()?;
    let load_secs = t_load.elapsed().as_secs_f64();
    let text = std::fs::read_to_string(texts)?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    anyhow::ensure!(!lines.is_empty(), "{}: no texts", texts.display());
    if let Some(out) = out {
        let first = enc.embed(&lines[..lines.len().min(8)])?;
        std::fs::write(out, serde_json::to_string(&first)?)?;
    }
    enc.embed(&lines[..lines.len().min(batch.max(1))])?; // warm-up
    let mut rates = Vec::new();
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        for chunk in lines.chunks(batch.max(1)) {
            enc.embed(chunk)?;
        }
        rates.push(lines.len() as f64 / t0.elapsed().as_secs_f64());
    }
    let mut single = Vec::new();
    for l in lines.iter().take(50) {
        let t0 = Instant::now();
        enc.embed_one(l)?;
        single.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let (rate, (lo, hi)) = median_spread(&mut rates);
    let (one, (one_lo, one_hi)) = median_spread(&mut single);
    Ok(format!(
        "{{\"rate\": {rate:.2}, \"min\": {lo:.2}, \"max\": {hi:.2}, \"single_ms\": {one:.3}, \"single_min\": {one_lo:.3}, \"single_max\": {one_hi:.3}, \"texts\": {}, \"batch\": {batch}, \"load_s\": {load_secs:.3}}}\n",
        lines.len()
    ))
}

/// The reward model's optimizer steps on fixed batches, for the PyTorch reference
/// (`benches/reference/reward_torch.py`): writes a fresh model's weights (the benchmark's
/// architecture), every training batch of the first epoch (padded observations, mask, axis
/// embeddings, winner and loser rows) and our BT loss on batch 0 before and after one AdamW step;
/// then times 60 optimizer steps (forward, BT loss, backward, AdamW) cycling over the batches.
fn reward_reference(
    project: &fpl_core::data::Project,
    cfg: &fpl_core::reward::RewardConfig,
    seqs: &fpl_core::reward::Sequences,
    text: &fpl_core::reward::TextTable,
    opts: &fpl_core::reward::RewardOptions,
    out_dir: &std::path::Path,
) -> anyhow::Result<String> {
    use candle_core::{Device, Tensor};
    use fpl_core::reward::{CondKey, PackedBatch, RewardModel, RewardTrainer, build_labels};
    // Each batch: the unique (episode, axis) items, their inputs, and winner/loser rows.
    struct Prepared {
        obs: Tensor,
        emb: Tensor,
        win: Vec<i64>,
        lose: Vec<i64>,
    }
    std::fs::create_dir_all(out_dir)?;
    let store = fpl_core::data::PreferenceStore::open(&project.prefs_path())?;
    let pairs = store.active_pairs();
    let axes = fpl_core::axes::PolicyAxes::load(project.root())?
        .ok_or_else(|| anyhow::anyhow!("benchmark project has no policy axes"))?;
    let labels = build_labels(&pairs, &axes, false, opts.ties, opts.seed)?;
    let dev = Device::Cpu;
    let mut batches = Vec::new();
    for chunk in labels.train.chunks(opts.batch.max(1)) {
        let mut items: Vec<(&str, &CondKey)> = Vec::new();
        let (mut win, mut lose) = (Vec::new(), Vec::new());
        for c in chunk {
            for (ep, side) in [(c.winner.as_str(), &mut win), (c.loser.as_str(), &mut lose)] {
                let i = items.iter().position(|it| it.0 == ep && *it.1 == c.cond).unwrap_or_else(|| {
                    items.push((ep, &c.cond));
                    items.len() - 1
                });
                side.push(i as i64);
            }
        }
        let ids: Vec<&str> = items.iter().map(|i| i.0).collect();
        let (obs, mask) = seqs.batch(&ids, &dev)?;
        let mut e = Vec::new();
        for (_, c) in &items {
            let v = match c {
                CondKey::Text(t) => text.get(t).ok_or_else(|| anyhow::anyhow!("no embedding for '{t}'"))?,
                CondKey::Axis(a) => &cfg.axis_embeddings[*a],
            };
            e.extend_from_slice(v);
        }
        let emb = Tensor::from_vec(e, (items.len(), cfg.net.text_dim), &dev)?;
        batches.push((Prepared { obs, emb, win, lose }, mask));
    }
    // Our side: the training step of `fpl reward train` (fpl_core::reward::RewardTrainer) on the
    // same comparisons, packed as training packs them.
    let packed = labels
        .train
        .chunks(opts.batch.max(1))
        .map(|chunk| PackedBatch::new(cfg, seqs, &chunk.iter().collect::<Vec<_>>(), text))
        .collect::<fpl_core::Result<Vec<_>>>()?;
    let model = RewardModel::new(cfg.clone(), opts.seed)?;
    model.save(&out_dir.join("weights.safetensors"))?;
    let mut tensors = std::collections::HashMap::new();
    for (k, (p, mask)) in batches.iter().enumerate() {
        tensors.insert(format!("obs{k}"), p.obs.clone());
        tensors.insert(format!("mask{k}"), mask.clone());
        tensors.insert(format!("emb{k}"), p.emb.clone());
        tensors.insert(format!("win{k}"), Tensor::from_vec(p.win.clone(), p.win.len(), &dev)?);
        tensors.insert(format!("lose{k}"), Tensor::from_vec(p.lose.clone(), p.lose.len(), &dev)?);
    }
    candle_core::safetensors::save(&tensors, out_dir.join("batches.safetensors"))?;
    let mut trainer = RewardTrainer::new(&model, opts.weight_decay);
    let (l0, g0) = trainer.loss_and_grads(&packed[0])?;
    trainer.step(&g0, opts.lr);
    let l1 = trainer.loss_and_grads(&packed[0])?.0;
    // Timing on a fresh model.
    let model = RewardModel::new(cfg.clone(), opts.seed)?;
    let mut trainer = RewardTrainer::new(&model, opts.weight_decay);
    let steps = 60;
    let mut times = Vec::with_capacity(steps);
    for s in 0..steps + 5 {
        let t0 = Instant::now();
        let (_, grads) = trainer.loss_and_grads(&packed[s % packed.len()])?;
        trainer.step(&grads, opts.lr);
        if s >= 5 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let mut rates: Vec<f64> = times.chunks(10).map(|c| c.len() as f64 / c.iter().sum::<f64>()).collect();
    let (rate, (lo, hi)) = median_spread(&mut rates);
    let params_n = model.param_count();
    let n = &cfg.net;
    let expected = serde_json::json!({
        "obs_dim": n.obs_dim, "d_model": n.d_model, "n_layers": n.n_layers, "n_heads": n.n_heads, "d_ff": n.d_ff,
        "text_dim": n.text_dim, "window": n.window, "position_slowdown": n.position.slowdown(),
        "axis_token": n.axis_token, "lr": opts.lr, "weight_decay": opts.weight_decay,
        "batches": batches.len(), "params": params_n, "loss0": l0, "loss1": l1,
        "steps": steps, "rate": rate, "min": lo, "max": hi,
    });
    std::fs::write(out_dir.join("expected.json"), serde_json::to_string_pretty(&expected)?)?;
    Ok(format!(
        "\nFixed-batch optimizer steps (forward + BT loss + backward + AdamW, {} batches of {} comparisons cycled, {steps} steps): {rate:.1} steps/s ({lo:.1}..{hi:.1}).\n",
        batches.len(),
        opts.batch
    ))
}
