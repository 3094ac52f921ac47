//! The policy runner in real MuJoCo, with policies small enough to need no long training:
//! a new target takes effect exactly at the next chunk boundary, a seed fixes a rollout (also
//! after save and reload), a policy that does not fit the task is refused, training lowers the
//! flow-matching loss, and rollouts are recorded with their provenance.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::{Project, Source, TaskKind};
use fpl_core::eval::{EvalSpec, PolicyController, RolloutOptions, evaluate, run_rollout};
use fpl_core::policy::{self, FlowPolicy, PolicyOptions, Target, folder};
use fpl_core::sim::{generate_demos, make_task};

/// A project with a few square demos and a briefly trained oracle-conditioned policy.
fn small_policy(dir: &std::path::Path, steps: usize) -> (Project, policy::TrainedPolicy) {
    let mut p = Project::create(dir, TaskKind::BimodalSquare).unwrap();
    p.add_episodes(&generate_demos(TaskKind::BimodalSquare, 6, 3, &|_| {}).unwrap()).unwrap();
    let recipe = fpl_core::methods::oracle_recipe(&p).unwrap();
    let mut opts = PolicyOptions { width: 64, ctx_width: 32, n_blocks: 1, ..PolicyOptions::default() };
    opts.train.steps = steps;
    opts.train.batch = 64;
    opts.train.warmup = 10;
    let trained = policy::train_on(&p, &recipe, &opts, &mut |_| true).unwrap();
    (p, trained)
}

#[test]
fn a_new_target_applies_at_the_next_chunk_boundary() {
    let dir = tempfile::tempdir().unwrap();
    let (_, trained) = small_policy(dir.path(), 20);
    let pol = &trained.policy;
    assert_eq!(pol.config.axes.len(), 2);
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let obs = task.reset(5);
    let (t0, t1) = (Target { values: vec![-1.0, -1.0] }, Target { values: vec![2.0, 2.0] });
    let mut same = PolicyController::new(pol, &t0, 9).unwrap();
    let mut switched = PolicyController::new(pol, &t0, 9).unwrap();
    let n_exec = pol.config.n_exec;
    for step in 0..2 * n_exec {
        if step == 3 {
            switched.set_target(&t1);
        }
        let (a, b) = (same.act(&obs).unwrap().map(f32::to_bits), switched.act(&obs).unwrap().map(f32::to_bits));
        if step < n_exec {
            assert_eq!(a, b, "step {step}: the chunk planned before the switch must run to its end");
        } else if step == n_exec {
            assert_ne!(a, b, "the first chunk after the switch must be planned with the new target");
        }
    }
    assert_eq!(switched.target(), t1.values.as_slice());
    assert_eq!(switched.chunks, 2);
}

#[test]
fn a_seed_fixes_the_rollout_and_rollouts_are_recorded_with_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let (mut project, trained) = small_policy(dir.path(), 20);
    let reloaded = folder::load(project.root(), &trained.id).unwrap();
    let target = Target { values: vec![1.0, 0.5] };
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let axes = trained.policy.config.axes.clone();
    let opts = RolloutOptions { id: "r".into(), policy_id: &trained.id, axes: &axes };
    let a = run_rollout(task.as_mut(), &trained.policy, 11, &target, &mut |_, _| None, &opts).unwrap();
    let b = run_rollout(task.as_mut(), &reloaded, 11, &target, &mut |_, _| None, &opts).unwrap();
    let c = run_rollout(task.as_mut(), &trained.policy, 12, &target, &mut |_, _| None, &opts).unwrap();
    assert_eq!(a.actions, b.actions, "same seed, same policy (reloaded), same target");
    assert_eq!(a.observations, b.observations);
    assert_ne!(a.actions, c.actions, "another seed gives another rollout");

    let spec = EvalSpec { kind: TaskKind::BimodalSquare, episodes: 2, target: &target, seed_base: 0, prefix: "ev" };
    let eps = evaluate(&trained.policy, &trained.id, &spec, &mut |_, _| {}).unwrap();
    // The episodes run on the pool's threads: the same episodes, in index order, on 1 and 3
    // threads, and progress is told of each once.
    let spec5 = EvalSpec { episodes: 5, ..spec };
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut seen = Vec::new();
        let eps = pool.install(|| evaluate(&trained.policy, &trained.id, &spec5, &mut |i, _| seen.push(i)).unwrap());
        seen.sort_unstable();
        assert_eq!(seen, [0, 1, 2, 3, 4]);
        eps
    };
    let (one, three) = (on(1), on(3));
    for (x, y) in one.iter().zip(&three) {
        assert_eq!((&x.meta.id, &x.actions, &x.observations), (&y.meta.id, &y.actions, &y.observations));
    }
    assert_eq!(one[1].actions, eps[1].actions);
    let m = &eps[0].meta;
    assert_eq!(m.source, Source::Rollout);
    assert_eq!(m.policy_id.as_deref(), Some(trained.id.as_str()));
    assert!((m.targets.as_ref().unwrap()[&axes[0]] - 1.0).abs() < 1e-6);
    assert_ne!(eps[0].meta.seed, eps[1].meta.seed);
    assert!(!project.episodes().iter().any(|d| d.seed == m.seed), "evaluation seeds are not demo seeds");
    project.add_episodes(&eps).unwrap();
    let back = project.load_episode("ev-000").unwrap();
    assert_eq!(back.actions, eps[0].actions);
}

#[test]
fn a_policy_that_does_not_fit_the_task_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, trained) = small_policy(dir.path(), 1);
    let mut task = make_task(TaskKind::ObjectRearrangement).unwrap();
    let axes = trained.policy.config.axes.clone();
    let opts = RolloutOptions { id: "r".into(), policy_id: "p", axes: &axes };
    let target = Target::zero(2);
    let err = run_rollout(task.as_mut(), &trained.policy, 1, &target, &mut |_, _| None, &opts).err().unwrap();
    let msg = err.to_string();
    assert!(msg.contains("23-D") && msg.contains("29-D"), "{msg}");
    let err = PolicyController::new(&trained.policy, &Target::zero(3), 0).err().unwrap();
    assert!(err.to_string().contains("2 axes"), "{err}");
    let missing = folder::load(dir.path(), "nope").err().unwrap().to_string();
    assert!(missing.contains("nope") && missing.contains(&trained.id), "{missing}");
}

#[test]
fn training_lowers_the_flow_matching_loss() {
    let dir = tempfile::tempdir().unwrap();
    let (_, trained) = small_policy(dir.path(), 400);
    let losses = &trained.training.losses;
    let (first, last) = (losses.first().unwrap().1, losses.last().unwrap().1);
    assert!(last < 0.6 * first, "loss went from {first} to {last}");
    assert!(trained.training.stopped.is_none());
    let _: &FlowPolicy = &trained.policy;
}

#[test]
fn the_plain_rust_forward_matches_candle() {
    let dir = tempfile::tempdir().unwrap();
    let (_, trained) = small_policy(dir.path(), 30);
    let pol = &trained.policy;
    let c = &pol.config.net;
    let mut rng = fpl_core::rng::Rng::new(4);
    let dev = candle_core::Device::Cpu;
    for t in [1.0f32, 0.55, 0.1] {
        let x: Vec<f32> = (0..c.chunk_dim()).map(|_| rng.normal() as f32).collect();
        let obs: Vec<f32> = (0..c.obs_width()).map(|_| rng.normal() as f32).collect();
        let z: Vec<f32> = (0..c.cond_dim).map(|_| rng.normal() as f32).collect();
        let fast = pol.output_fast(&x, t, &obs, &z).unwrap();
        let slow = pol
            .output(
                &candle_core::Tensor::from_vec(x.clone(), (1, c.chunk_dim()), &dev).unwrap(),
                &candle_core::Tensor::from_vec(vec![t], (1, 1), &dev).unwrap(),
                &candle_core::Tensor::from_vec(obs, (1, c.obs_width()), &dev).unwrap(),
                Some(&candle_core::Tensor::from_vec(z, (1, c.cond_dim), &dev).unwrap()),
            )
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let worst = fast.iter().zip(&slow).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-4, "t {t}: largest difference {worst}");
    }
}
