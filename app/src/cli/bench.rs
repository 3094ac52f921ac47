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
