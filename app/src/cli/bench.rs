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
