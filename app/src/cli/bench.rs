//! `fpl bench sim`: environment steps per second against a bare `mj_step` loop on the same model,
//! in the same run, and the wall time of generating demos.

use std::time::Instant;

use fpl_core::data::TaskKind;
use fpl_core::sim::{generate_demos, make_task, world::SUBSTEPS};

/// Runs the simulator benchmark and returns a Markdown report.
pub fn sim(task: &str, control_steps: usize, demos: usize, repeats: usize) -> anyhow::Result<String> {
    let kind = TaskKind::parse(task)?;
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
pub fn reward(epochs: usize) -> anyhow::Result<String> {
    use fpl_core::reward::{RewardOptions, Sequences};
    let dir = tempfile_dir()?;
    let root = dir.join("bench-reward");
    super::demos::run("bimodal-square", 200, 0, &root, true)?;
    super::annotate::run(&super::annotate::AnnotateArgs {
        project: &root,
        pairs: 100,
        single: false,
        mistake_rate: 0.0,
        seed: 0,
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
    let params: usize = loaded.model.varmap.all_vars().iter().map(|v| v.elem_count()).sum();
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
pub fn policy(steps: usize, episodes: usize) -> anyhow::Result<String> {
    use fpl_core::policy::{self, PolicyOptions, Target};
    let dir = tempfile_dir()?;
    let root = dir.join("bench-policy");
    super::demos::run("bimodal-square", 200, 0, &root, true)?;
    let project = fpl_core::data::Project::open(&root)?;
    let recipe = policy::oracle_recipe(&project)?;
    let mut opts = PolicyOptions::default();
    opts.train.steps = steps;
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
    let params: usize = pol.varmap.all_vars().iter().map(|v| v.elem_count()).sum();
    let ep = project.load_episode(&project.episodes()[0].id)?;
    let target = Target { values: vec![1.0; pol.config.axes.len()] };
    let mut rng = fpl_core::rng::Rng::new(0);
    let mut lat = Vec::new();
    for t in 0..300 {
        let t = t % ep.meta.len;
        let t0 = Instant::now();
        let n = pol.config.net.frames_needed();
        let frames: Vec<&[f32]> = (0..n).map(|k| ep.obs((t + k + 1).saturating_sub(n))).collect();
        pol.sample_chunk(&frames, t, &target.values, &mut rng)?;
        lat.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let (lat_med, (lat_lo, lat_hi)) = median_spread(&mut lat[50..].to_vec());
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
        "| evaluation episodes/s (policy + MuJoCo, {episodes} episodes, {eval_steps} control steps) | {:.2} | |\n",
        episodes as f64 / eval_secs
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(out)
}
