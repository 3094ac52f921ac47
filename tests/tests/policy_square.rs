//! The FPL policy on Bimodal Square (paper section 5): 200 demos, 100 oracle pairs, a reward
//! model, and a reward-conditioned flow policy trained on every episode. Asserts success with
//! "fast + right peg" (a combination no demo shows), steering to the left peg, a target switched
//! mid-episode, bit-identical reruns, and FPL's throughput above BC's on the same project (the
//! BC policy trained with BC's own settings from the file). The project is data seed
//! `ACCEPTANCE_SEED` (1500, a test seed that no tuning used: `fpl_tests::labelled_project`).
//!
//! Everything is the task's default recipe, as `fpl experiment` and `fpl policy train` use it:
//! the reward and policy settings of `core/src/methods/task_settings/bimodal-square.toml` (grip
//! timer, clamped inputs, temperature, guidance, the refitted reward) and its `[eval]` rule for
//! the targets (`fpl eval --auto-target`): speed at +2 sigma, the peg at its upper decile for
//! "fast + right" and its lower decile for "fast + left".
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Peg, Source, TaskKind};
use fpl_core::eval::{EvalSpec, RolloutOptions, evaluate, metrics, recipe_target, run_rollout};
use fpl_core::methods::Ask;
use fpl_core::policy::{self, Target};
use fpl_core::reward::{self, RewardOptions};
use fpl_core::sim::make_task;

const EVAL_EPISODES: usize = 50;

/// The paper's metrics of `EVAL_EPISODES` held-out rollouts at `target`.
fn eval_at(pol: &policy::FlowPolicy, id: &str, target: &Target, prefix: &str) -> fpl_core::eval::Metrics {
    let spec = EvalSpec { kind: TaskKind::BimodalSquare, episodes: EVAL_EPISODES, target, seed_base: 0, prefix };
    let eps = evaluate(pol, id, &spec, &mut |_, _| {}).unwrap();
    metrics(&eps.iter().map(|e| e.meta.clone()).collect::<Vec<_>>())
}

#[test]
fn fpl_policy_composes_and_steers_on_bimodal_square() {
    let dir = tempfile::tempdir().unwrap();
    let (project, cache) = fpl_tests::labelled_project(dir.path(), TaskKind::BimodalSquare, 200, 100, &[]).unwrap();
    let settings = fpl_core::methods::task_settings(TaskKind::BimodalSquare).unwrap();
    let ropts = settings.reward_options(RewardOptions { epochs: 50, stride: 8, ..RewardOptions::default() });
    reward::train_project(&project, &ropts, cache.map(), &mut |_| {}).unwrap();
    let recipe = fpl_core::methods::fpl_recipe(&project).unwrap();
    assert_eq!(recipe.episodes.len(), 200);
    let opts = settings.policy_options();
    let trained = policy::train_on(&project, &recipe, &opts, &mut |_| true).unwrap();
    let pol = &trained.policy;
    assert_eq!(pol.config.guidance.to_bits(), settings.policy.guidance.to_bits(), "the task's guidance");
    // Reloading gives the same policy.
    let pol2 = policy::folder::load(project.root(), &trained.id).unwrap();

    let right_demo_len: Vec<f64> = project
        .episodes()
        .iter()
        .filter(|m| m.source == Source::Demo && m.first_success_step.is_some())
        .filter_map(|m| m.first_success_step)
        .map(|s| s as f64)
        .collect();
    let mean_right_demo = right_demo_len.iter().sum::<f64>() / right_demo_len.len() as f64;
    let fastest_right_demo = right_demo_len.iter().copied().fold(f64::INFINITY, f64::min);

    let fast_right = recipe_target(&recipe, TaskKind::BimodalSquare, Ask::Best).unwrap();
    println!("target fast + right: {fast_right:?}");
    let m = eval_at(pol, &trained.id, &fast_right, "fr");
    println!(
        "fast + right: {m:?}; right-peg demos reach the peg at step {mean_right_demo:.1} on average, the fastest at {fastest_right_demo}"
    );
    assert!(m.success >= 0.9, "success {:.2} with target fast + right", m.success);
    let t1s = m.t1s.unwrap();
    let fpl_throughput = m.throughput;
    // Composition: faster to the right peg than any right-peg demo (the fast demos are left-peg).
    assert!(t1s < fastest_right_demo, "T1S {t1s:.1} is not below the fastest right-peg demo's {fastest_right_demo}");

    let fast_left = recipe_target(&recipe, TaskKind::BimodalSquare, Ask::Inverted).unwrap();
    println!("target fast + left: {fast_left:?}");
    let m = eval_at(pol, &trained.id, &fast_left, "fl");
    println!("fast + left: {m:?}");
    let left_share = m.peg_left as f64 / EVAL_EPISODES as f64;
    assert!(left_share >= 0.8, "only {left_share:.2} of the episodes put the nut on the left peg");

    // Start toward the left peg, switch to the right once the nut is held: it ends on the right.
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let axes = pol.config.axes.clone();
    let opts = RolloutOptions { id: "switch".into(), policy_id: &trained.id, axes: &axes };
    let mut switched_at = None;
    let mut switched = 0;
    for seed in 0..5u64 {
        let mut schedule = |step: usize, t: &dyn fpl_core::sim::Task| {
            (switched_at.is_none() && t.held_object().is_some()).then(|| {
                switched_at = Some(step);
                fast_right.clone()
            })
        };
        let ep = run_rollout(task.as_mut(), pol, 7_000 + seed, &fast_left, &mut schedule, &opts).unwrap();
        if switched_at.is_some() && matches!(ep.meta.outcome, fpl_core::data::Outcome::Square { peg: Peg::Right }) {
            switched += 1;
        }
        switched_at = None;
    }
    assert!(switched >= 4, "only {switched} of 5 switched rollouts ended on the right peg");

    // FPL above BC on the same project and evaluation seeds: BC (the demos, unconditioned) at
    // its own settings from the file, FPL at fast + right.
    let bc_recipe = fpl_core::methods::recipe(&project, fpl_core::methods::Method::Bc).unwrap();
    let mut bc_opts = settings.policy_options_for(fpl_core::methods::Method::Bc);
    bc_opts.id = Some("bc".into());
    let bc = policy::train_on(&project, &bc_recipe, &bc_opts, &mut |_| true).unwrap();
    let bc_m = eval_at(&bc.policy, "bc", &Target::zero(0), "bc");
    println!("bc: {bc_m:?}");
    assert!(
        fpl_throughput > bc_m.throughput,
        "FPL's throughput {fpl_throughput:.3} is not above BC's {:.3} on the same project",
        bc_m.throughput
    );

    // Determinism: same seed, same policy, same target -> identical rollout (also after reload).
    let a = run_rollout(task.as_mut(), pol, 42, &fast_right, &mut |_, _| None, &opts).unwrap();
    let b = run_rollout(task.as_mut(), &pol2, 42, &fast_right, &mut |_, _| None, &opts).unwrap();
    assert_eq!(a.actions, b.actions);
    assert_eq!(a.observations, b.observations);
}
