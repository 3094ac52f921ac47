//! `fpl experiment` end to end at small sizes: one seed, BC and FPL on Bimodal Square (demos,
//! oracle labels, reward model, policies, normal and inverted evaluation), the output files and
//! the table's format, resuming without recomputing, and the errors for bad settings.
#![allow(clippy::unwrap_used, reason = "tests")]

use std::path::Path;

use fpl_app::cli::args::ExperimentTask;
use fpl_app::cli::experiment::{ExperimentArgs, Settings, run};

fn args(out: &Path, methods: &str, seeds: usize) -> ExperimentArgs {
    ExperimentArgs {
        command: None,
        settings: Settings {
            task: Some(ExperimentTask::BimodalSquare),
            seeds: Some(seeds),
            methods: Some(methods.split(',').map(|m| fpl_core::methods::Method::parse(m).unwrap()).collect()),
            demos: Some(12),
            pairs: Some(10),
            rollouts: Some(2),
            eval_episodes: Some(3),
            policy_steps: Some(60),
            reward_epochs: Some(2),
            mix: None,
            split: None,
        },
        out: Some(out.to_path_buf()),
        jobs: 2,
    }
}

#[test]
fn experiment_runs_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let report = run(&args(&out, "bc,fpl", 1)).unwrap();
    assert!(report.contains("| BC |") && report.contains("| FPL |"), "{report}");

    // The table: the main table plus the two Bimodal Square tables, mean ± s.e. cells.
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(table.contains("| Method | Object rearrangement (success) | Bimodal square (throughput) |"), "{table}");
    assert!(table.contains("Bimodal Square, inverted"), "{table}");
    let fpl_row = table.lines().find(|l| l.starts_with("| FPL |")).unwrap();
    assert_eq!(fpl_row.matches('±').count(), 2, "{fpl_row}");
    assert!(fpl_row.contains('–'), "no rearrangement cell without that task: {fpl_row}");
    // The time split: one row per method plus the column sums, a policy column among the phases.
    let split = &table[table.find("Time by phase").unwrap()..];
    assert!(split.contains("| Method |") && split.contains(" policy |") && split.contains("| all |"), "{split}");
    assert!(split.lines().any(|l| l.starts_with("| FPL |")), "{split}");

    // CSV: one row per (eval, method, metric); both methods, both evaluations.
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("task,eval,method,seed,metric,value"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == 6 && r[5].parse::<f64>().is_ok()), "{csv}");
    for m in ["bc", "fpl"] {
        for e in ["normal", "inverted"] {
            assert!(rows.iter().any(|r| r[1] == e && r[2] == m && r[4] == "throughput"), "{m} {e}: {csv}");
        }
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let units = json.as_array().unwrap();
    assert_eq!(units.len(), 2);
    for u in units {
        assert_eq!(u["evals"].as_array().unwrap().len(), 2);
        assert_eq!(u["evals"][0]["episodes"].as_array().unwrap().len(), 3);
    }
    // FPL is conditioned on the reward model's axes and evaluated at two different targets.
    let fpl = units.iter().find(|u| u["method"] == "fpl").unwrap();
    assert_eq!(fpl["evals"][0]["axes"].as_array().unwrap().len(), 2);
    assert_ne!(fpl["evals"][0]["target"], fpl["evals"][1]["target"]);
    for png in ["throughput.png", "time_to_success.png", "steerability.png"] {
        let img = image::open(out.join(png)).unwrap();
        assert!(img.width() > 500 && img.height() > 300, "{png}");
    }

    // Resuming: nothing is recomputed, the results are the same.
    let before = std::fs::read_to_string(out.join("results.json")).unwrap();
    run(&args(&out, "bc,fpl", 1)).unwrap();
    assert_eq!(std::fs::read_to_string(out.join("results.json")).unwrap(), before);
    // Each invocation logs its wall time and how many units it computed: 2, then none.
    let runs: Vec<serde_json::Value> = std::fs::read_to_string(out.join("wall_time.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(runs.len(), 2);
    assert_eq!((runs[0]["units_computed"].as_u64(), runs[1]["units_computed"].as_u64()), (Some(2), Some(0)));
    assert!(runs[0]["wall_seconds"].as_f64().unwrap() > 0.0);

    // Other settings in the same folder are refused, naming the setting.
    let err = run(&args(&out, "bc,fpl", 2)).unwrap_err().to_string();
    assert!(err.contains("other settings") && err.contains("seeds"), "{err}");
}

#[test]
fn experiment_refuses_bad_settings() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    // A method name is checked where clap parses the flag.
    let parsed = <fpl_app::cli::command::Cli as clap::Parser>::try_parse_from([
        "fpl",
        "experiment",
        "--methods",
        "bc,dagger",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = parsed.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("invalid value 'dagger'") && err.contains("filtered-bc"), "{err}");
    // The oracle trains a policy but is not a column of the table.
    assert!(!err.contains("oracle"), "{err}");
    let mut oracle = args(&out, "bc", 1);
    oracle.settings.methods = Some(vec![fpl_core::methods::Method::Oracle]);
    let err = run(&oracle).unwrap_err().to_string();
    assert!(err.contains("method oracle is not one of the table's"), "{err}");
    let err = run(&args(&out, "bc", 0)).unwrap_err().to_string();
    assert!(err.contains("--seeds must be at least 1"), "{err}");
    assert!(!out.exists(), "a refused run leaves no folder");
}

/// The test split: its seeds (1000, ...) are recorded per unit and in config.json, and the
/// commands that choose settings refuse its folders.
#[test]
fn test_split_runs_on_test_seeds_and_refuses_tuning() {
    use fpl_app::cli::args::SplitArg;
    use fpl_app::cli::experiment::ExperimentCommand;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let mut a = args(&out, "bc", 1);
    a.settings.split = Some(SplitArg::Test);
    run(&a).unwrap();
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["split"], "test");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!((json[0]["seed"].as_u64(), json[0]["split"].as_str()), (Some(1000), Some("test")));
    let demos = out.join("work/bimodal-square/seed-1000/demos");
    assert!(demos.join("fpl.toml").is_file());

    // eval-grid chooses targets: refused on the test split's project, naming the seed.
    let axis = fpl_app::cli::eval_grid::parse_axis("speed=0,1").unwrap();
    let sampling = fpl_app::cli::policy::Sampling::default();
    let err = fpl_app::cli::eval_grid::run_grid(
        &demos,
        "bc",
        sampling,
        fpl_core::data::TaskKind::BimodalSquare,
        axis.clone(),
        axis,
        1,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("1000") && err.contains("test seed"), "{err}");

    // Tuning on the test split is refused before anything runs.
    let mut settings = args(&out, "bc", 1).settings;
    settings.split = Some(SplitArg::Test);
    let grid = dir.path().join("grid.toml");
    std::fs::write(&grid, "temperature = [1.0]\n").unwrap();
    let tune_out = dir.path().join("tune");
    let t = ExperimentArgs {
        command: Some(ExperimentCommand::Tune { settings, grid, out: tune_out.clone(), jobs: 1 }),
        settings: Settings::default(),
        out: None,
        jobs: 1,
    };
    let err = run(&t).unwrap_err().to_string();
    assert!(err.contains("dev seeds only"), "{err}");
    assert!(!tune_out.exists());
}

/// `fpl experiment tune` on a tiny grid and budget: every method over the same points (guidance
/// only where it applies), each method's choice is its best dev mean, written as
/// `[method.<name>]` tables that the task's settings file accepts.
#[test]
fn tune_picks_each_methods_best_point_and_writes_it() {
    use fpl_app::cli::experiment::ExperimentCommand;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tune");
    let grid = dir.path().join("grid.toml");
    std::fs::write(&grid, "temperature = [1.0, 1.5]\nguidance = [1.0, 2.0]\n").unwrap();
    let t = ExperimentArgs {
        command: Some(ExperimentCommand::Tune {
            settings: args(&out, "bc,fpl", 1).settings,
            grid,
            out: out.clone(),
            jobs: 2,
        }),
        settings: Settings::default(),
        out: None,
        jobs: 1,
    };
    let report = run(&t).unwrap();
    let tuned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tuned.json")).unwrap()).unwrap();
    let cells = tuned["cells"].as_array().unwrap();
    let of = |m: &str| cells.iter().filter(|c| c["method"] == m).collect::<Vec<_>>();
    // BC is unconditioned: guidance does not apply, two points; FPL gets all four.
    assert_eq!((of("bc").len(), of("fpl").len()), (2, 4), "{report}");
    for m in ["bc", "fpl"] {
        let cells = of(m);
        let chosen: Vec<_> = cells.iter().filter(|c| c["chosen"] == true).collect();
        assert_eq!(chosen.len(), 1, "{m}: {report}");
        let best = cells.iter().map(|c| c["mean"].as_f64().unwrap()).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(chosen[0]["mean"].as_f64().unwrap().to_bits(), best.to_bits(), "{m}: {report}");
    }
    let chosen = std::fs::read_to_string(out.join("chosen-bimodal-square.toml")).unwrap();
    assert!(chosen.contains("[method.bc]") && chosen.contains("[method.fpl]"), "{chosen}");
    let bc_table = &chosen[chosen.find("[method.bc]").unwrap()..chosen.find("[method.fpl]").unwrap()];
    assert!(!bc_table.contains("guidance"), "{chosen}");
    // The chosen tables are what a task's settings file accepts.
    let tables: toml::Table = toml::from_str(&chosen).unwrap();
    let knobs: std::collections::BTreeMap<String, fpl_core::methods::PolicyKnobs> =
        tables["method"].clone().try_into().unwrap();
    assert_eq!(knobs.len(), 2);
    assert!(std::fs::read_to_string(out.join("grid.md")).unwrap().contains("| fpl | temperature=1.5 guidance=2 |"));
}

/// Algorithm 1: two iterations on a small project; every iteration's labels, reward model,
/// policy and rollouts stay in the project with their provenance.
#[test]
fn loop_keeps_every_iteration() {
    use fpl_core::data::{PreferenceStore, Project, Source, TaskKind};
    use fpl_core::eval::iterate::{IterateOptions, iterate};

    let dir = tempfile::tempdir().unwrap();
    let mut project = Project::create(dir.path(), TaskKind::BimodalSquare).unwrap();
    project.add_episodes(&fpl_core::sim::generate_demos(TaskKind::BimodalSquare, 10, 3, &|_| {}).unwrap()).unwrap();
    let mut policy = fpl_core::policy::PolicyOptions { width: 64, ctx_width: 32, n_blocks: 1, ..Default::default() };
    policy.train.steps = 20;
    policy.train.batch = 32;
    policy.train.warmup = 2;
    let opts = IterateOptions {
        iterations: 2,
        pairs: 8,
        rollouts: 2,
        seed: 0,
        reward: fpl_core::reward::RewardOptions { epochs: 2, stride: 16, ..Default::default() },
        policy,
    };
    let mut lines = Vec::new();
    let reports = iterate(&mut project, &opts, &mut |l| lines.push(l.to_owned())).unwrap();
    assert_eq!(reports.iter().map(|r| r.iteration).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(reports.iter().map(|r| r.pairs_total).collect::<Vec<_>>(), [8, 16]);
    let project = Project::open(dir.path()).unwrap();
    for (i, r) in reports.iter().enumerate() {
        let it = u32::try_from(i + 1).unwrap();
        let rollouts: Vec<_> = project.episodes().iter().filter(|m| m.iteration == Some(it)).collect();
        assert_eq!(rollouts.len(), 2, "iteration {it}");
        assert!(rollouts.iter().all(|m| m.source == Source::Rollout && m.policy_id.as_deref() == Some(&r.policy_id)));
        assert!(rollouts.iter().all(|m| m.targets.as_ref().is_some_and(|t| t.len() == r.axes.len())));
        assert!(dir.path().join("policies").join(&r.policy_id).join("config.json").exists(), "{}", r.policy_id);
        assert!(dir.path().join("models").join(&r.reward_model).join("stats.json").exists(), "{}", r.reward_model);
    }
    assert_ne!(reports[0].reward_model, reports[1].reward_model);
    // The second iteration's pairs could include the first iteration's rollouts.
    let store = PreferenceStore::open(&project.prefs_path()).unwrap();
    assert_eq!(store.active_pairs().len(), 16);
    assert!(lines.iter().any(|l| l.contains("pool of 12 episodes")), "{lines:?}");
}
