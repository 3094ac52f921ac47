//! `fpl policy train` and `fpl eval` end to end on a small real project: the FPL recipe on a
//! trained reward model, evaluation with named, synonym and automatic targets, recording the
//! rollouts, and the errors a user gets for bad targets, tasks and policies.

use fpl_app::cli::args::ModeArg;
use fpl_app::cli::{annotate, axes, demos, policy, reward};
use fpl_core::data::TaskKind;
use fpl_core::methods::Method;
use fpl_core::policy::PolicyOptions;
use fpl_core::reward::RewardOptions;

fn small_opts(steps: usize) -> PolicyOptions {
    let mut o = PolicyOptions { width: 64, ctx_width: 32, n_blocks: 1, ..PolicyOptions::default() };
    o.train.steps = steps;
    o.train.batch = 32;
    o.train.warmup = 5;
    o
}

#[test]
fn policy_train_and_eval_commands() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("proj");
    demos::run(TaskKind::BimodalSquare, 8, 5, &root, false).unwrap();
    let err = policy::train(&root, Method::Fpl, &small_opts(5)).unwrap_err().to_string();
    assert!(err.contains("no reward model"), "{err}");
    annotate::run(&annotate::AnnotateArgs {
        project: &root,
        pairs: 10,
        single: false,
        mistake_rate: 0.0,
        seed: 1,
        uncertain: false,
        marks: 0.0,
        descriptive: false,
    })
    .unwrap();
    axes::run(&root, true, None).unwrap();
    reward::train(&root, ModeArg::Text, &RewardOptions { epochs: 2, stride: 16, ..RewardOptions::default() }).unwrap();
    let out = policy::train(&root, Method::Fpl, &small_opts(20)).unwrap();
    assert!(out.contains("trained policy fpl-s0 (fpl) on 8 episodes"), "{out}");
    assert!(out.contains("conditioned on: "), "{out}");

    // The binary starts from the task's settings file and names it in training.json; a flag
    // given on the command line wins over the file.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fpl"))
        .args([
            "policy",
            "train",
            "--project",
            root.to_str().unwrap(),
            "--steps",
            "5",
            "--id",
            "fpl-bin",
            "--grip-timer",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("settings: core/src/methods/task_settings/bimodal-square.toml (grip timer on,"),
        "{stdout}"
    );
    let json = std::fs::read_to_string(fpl_core::policy::policy_dir(&root, "fpl-bin").join("training.json")).unwrap();
    let t = serde_json::from_str::<fpl_core::policy::PolicyTraining>(&json).unwrap();
    let file = fpl_core::methods::task_settings(TaskKind::BimodalSquare).unwrap();
    assert_eq!(t.settings.as_deref(), Some("core/src/methods/task_settings/bimodal-square.toml"));
    assert_eq!((t.steps, t.batch), (5, file.policy.batch));
    let cfg = fpl_core::policy::folder::load(&root, "fpl-bin").unwrap().config;
    assert!(cfg.net.grip_timer);
    assert_eq!(!cfg.norm.obs_range.is_empty(), file.policy.clamp_inputs);

    // Grip timer and clamped inputs: recorded in the policy's config (the clock input is the
    // timer; the range covers every frame value, the data's extremes inside it), and the policy
    // runs in the simulator.
    let mut gt = small_opts(10);
    gt.id = Some("fpl-gt".into());
    gt.grip_timer = true;
    gt.clamp_inputs = true;
    policy::train(&root, Method::Fpl, &gt).unwrap();
    let loaded = fpl_core::policy::folder::load(&root, "fpl-gt").unwrap();
    let (net, norm) = (&loaded.config.net, &loaded.config.norm);
    assert!(net.grip_timer && net.clock, "{net:?}");
    assert_eq!(norm.obs_range.len(), norm.obs_mean.len());
    assert!(norm.obs_range.iter().zip(&norm.obs_mean).all(|(r, m)| r[0] <= *m && *m <= r[1]), "{:?}", norm.obs_range);
    policy::eval(
        &root,
        "fpl-gt",
        TaskKind::BimodalSquare,
        1,
        &policy::EvalArgs { auto_target: true, ..Default::default() },
    )
    .unwrap();
    assert!(fpl_core::policy::folder::load(&root, "fpl-s0").unwrap().config.norm.obs_range.is_empty());

    // The transformer policy (--net transformer, here tiny): trains, is recorded as such, and
    // runs in the simulator.
    let mut tf = small_opts(10);
    tf.id = Some("fpl-tf".into());
    tf.arch = fpl_core::policy::Arch::Transformer(fpl_core::policy::TransformerConfig {
        d_model: 16,
        heads: 2,
        d_ff: 32,
        layers: 1,
    });
    policy::train(&root, Method::Fpl, &tf).unwrap();
    let json = std::fs::read_to_string(fpl_core::policy::policy_dir(&root, "fpl-tf").join("training.json")).unwrap();
    assert_eq!(serde_json::from_str::<fpl_core::policy::PolicyTraining>(&json).unwrap().net, "transformer");
    let loaded = fpl_core::policy::folder::load(&root, "fpl-tf").unwrap();
    assert!(matches!(loaded.config.net.arch, fpl_core::policy::Arch::Transformer(_)), "{:?}", loaded.config.net);
    policy::eval(&root, "fpl-tf", TaskKind::BimodalSquare, 1, &policy::EvalArgs::default()).unwrap();

    // The policy axes are the confirmed groups; find their names for the targets.
    let groups = fpl_core::axes::PolicyAxes::load(&root).unwrap().unwrap();
    let names = groups.names();
    let speed = names[groups.axis_of("speed").unwrap()].to_owned();
    let out = policy::eval(
        &root,
        "fpl-s0",
        TaskKind::BimodalSquare,
        2,
        &policy::EvalArgs { target: Some(&format!("{speed}=1.5")), record: true, ..Default::default() },
    )
    .unwrap();
    assert!(out.contains("success") && out.contains("throughput") && out.contains("nut on left"), "{out}");
    assert!(out.contains("recorded 2 rollouts"), "{out}");
    // Every executed chunk was sampled and counted: two rollouts of up to 500 steps, 8 per chunk.
    let line = out.lines().find(|l| l.contains("chunks at the sampling bound")).expect("the saturation line");
    let counts: Vec<usize> = line.split(|c: char| !c.is_ascii_digit()).filter_map(|w| w.parse().ok()).collect();
    assert!(counts.len() >= 2 && counts[0] <= counts[1] && (2..=2 * 63).contains(&counts[1]), "{line}");
    let project = fpl_core::data::Project::open(&root).unwrap();
    let rollouts: Vec<_> = project.episodes().iter().filter(|m| m.source == fpl_core::data::Source::Rollout).collect();
    assert_eq!(rollouts.len(), 2);
    assert!((rollouts[0].targets.as_ref().unwrap()[&speed] - 1.5).abs() < 1e-6);
    // A phrasing of the group works as a target name; the automatic target needs no values.
    policy::eval(
        &root,
        "fpl-s0",
        TaskKind::BimodalSquareInverted,
        1,
        &policy::EvalArgs { target: Some("fast=1"), ..Default::default() },
    )
    .unwrap();
    let out = policy::eval(
        &root,
        "fpl-s0",
        TaskKind::BimodalSquare,
        1,
        &policy::EvalArgs { auto_target: true, ..Default::default() },
    )
    .unwrap();
    assert!(out.contains("target [") && out.contains("temperature 1"), "{out}");
    let sampling = policy::Sampling { temperature: Some(0.5), guidance: Some(2.0) };
    let args = policy::EvalArgs { auto_target: true, sampling, ..Default::default() };
    let out = policy::eval(&root, "fpl-s0", TaskKind::BimodalSquare, 1, &args).unwrap();
    assert!(out.contains("temperature 0.5, guidance 2"), "{out}");
    let sampling = policy::Sampling { temperature: Some(9.0), ..Default::default() };
    let args = policy::EvalArgs { sampling, ..Default::default() };
    let err = format!("{:#}", policy::eval(&root, "fpl-s0", TaskKind::BimodalSquare, 1, &args).unwrap_err());
    assert!(err.contains("--temperature 9"), "{err}");
    let sampling = policy::Sampling { guidance: Some(-1.0), ..Default::default() };
    let args = policy::EvalArgs { sampling, ..Default::default() };
    let err = format!("{:#}", policy::eval(&root, "fpl-s0", TaskKind::BimodalSquare, 1, &args).unwrap_err());
    assert!(err.contains("--guidance -1"), "{err}");

    let err = policy::eval(
        &root,
        "fpl-s0",
        TaskKind::BimodalSquare,
        1,
        &policy::EvalArgs { target: Some("gentleness=1"), ..Default::default() },
    )
    .unwrap_err();
    let err = format!("{err:#}");
    assert!(err.contains("gentleness") && err.contains(&speed), "{err}");
    let err = format!(
        "{:#}",
        policy::eval(
            &root,
            "fpl-s0",
            TaskKind::BimodalSquare,
            1,
            &policy::EvalArgs { target: Some("speed=9"), ..Default::default() }
        )
        .unwrap_err()
    );
    assert!(err.contains("outside [-5, 5]"), "{err}");
    let err = format!(
        "{:#}",
        policy::eval(&root, "fpl-s0", TaskKind::ObjectRearrangement, 1, &policy::EvalArgs::default()).unwrap_err()
    );
    assert!(err.contains("bimodal-square"), "{err}");
    let err = format!(
        "{:#}",
        policy::eval(&root, "missing", TaskKind::BimodalSquare, 1, &policy::EvalArgs::default()).unwrap_err()
    );
    assert!(err.contains("no policy 'missing'") && err.contains("fpl-s0"), "{err}");
}
