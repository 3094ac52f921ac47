//! Oracle verdicts against simulator ground truth on constructed pairs, and preference round trips.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::data::Peg;
use fpl_core::data::{
    Episode, PairRecord, Source, TaskKind, Verdict, export_fpl_layout, import_fpl_layout, same_judgement,
};
use fpl_core::oracle::{Oracle, OracleConfig, axis_values, task_axes};
use fpl_core::rng::Rng;
use fpl_core::sim::expert::{Expert, RearrangeExpert, RearrangePlan, SquareExpert, SquarePlan};
use fpl_core::sim::{make_task, run_episode};

fn square(peg: Peg, sf: f64, seed: u64) -> Episode {
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    let mut ex = SquareExpert::new(
        SquarePlan { peg, speed_factor: sf, jitter_m: 0.05, peg_offset_m: [0.0, 0.0] },
        Rng::new(seed),
    );
    let rec = run_episode(task.as_mut(), seed, 600, |t, _| ex.act(t));
    rec.finish(task.as_ref(), format!("sq-{seed}"), Source::Demo, seed)
}

fn rearrange(plan: RearrangePlan, seed: u64) -> Episode {
    let mut task = make_task(TaskKind::ObjectRearrangement).unwrap();
    let mut ex = RearrangeExpert::new(plan, Rng::new(seed));
    let rec = run_episode(task.as_mut(), seed, 900, |t, _| ex.act(t));
    rec.finish(task.as_ref(), format!("re-{seed}"), Source::Demo, seed)
}

fn verdict_on(oracle: &mut Oracle, task: TaskKind, a: &Episode, b: &Episode, axis: &str) -> Verdict {
    let i = task_axes(task).iter().position(|x| x.name == axis).unwrap();
    oracle.label(&a.meta, &b.meta)[i].verdict
}

fn exact() -> OracleConfig {
    OracleConfig { single: false, mistake_rate: 0.0, seed: 1, marks: 0.0, descriptive: false }
}

#[test]
fn square_oracle_prefers_faster_and_right_peg() {
    // Speed factors far enough apart that no demo's own pace (issue 48: up to +/-20%, each phase
    // +/-25%) can reorder them.
    let fast_right = square(Peg::Right, 1.5, 1);
    let slow_right = square(Peg::Right, 4.0, 2);
    let left = square(Peg::Left, 3.0, 3);
    let mut o = Oracle::new(TaskKind::BimodalSquare, exact());
    let t = TaskKind::BimodalSquare;
    assert_eq!(verdict_on(&mut o, t, &fast_right, &slow_right, "speed"), Verdict::A);
    assert_eq!(verdict_on(&mut o, t, &slow_right, &fast_right, "speed"), Verdict::B);
    assert_eq!(verdict_on(&mut o, t, &fast_right, &slow_right, "right peg"), Verdict::Equal);
    assert_eq!(verdict_on(&mut o, t, &left, &fast_right, "right peg"), Verdict::B);
    // Same speed factor on both pegs: speed inside the Equal band.
    let left_same = square(Peg::Left, 1.5, 1);
    let dv = (axis_values(&left_same.meta)[0] - axis_values(&fast_right.meta)[0]).abs();
    assert!(dv < 0.015, "same speed factor, speed differs by {dv}");
    assert_eq!(verdict_on(&mut o, t, &left_same, &fast_right, "speed"), Verdict::Equal);
}

#[test]
fn rearrangement_oracle_prefers_careful_placement() {
    let careful = rearrange(RearrangePlan::careful_canonical(), 1);
    let mut dropped_plan = RearrangePlan::careful_canonical();
    dropped_plan.release_h_m = [0.19, 0.07];
    let dropped = rearrange(dropped_plan, 2);
    let t = TaskKind::ObjectRearrangement;
    let mut o = Oracle::new(t, exact());
    assert_eq!(verdict_on(&mut o, t, &careful, &dropped, "bread dropped"), Verdict::A);
    assert_eq!(verdict_on(&mut o, t, &careful, &dropped, "can dropped"), Verdict::Equal);
    assert_eq!(verdict_on(&mut o, t, &careful, &dropped, "bread placed"), Verdict::Equal);
    let mut single = Oracle::new(t, OracleConfig { single: true, ..exact() });
    let labels = single.label(&careful.meta, &dropped.meta);
    assert_eq!(labels.len(), 1);
    assert_eq!(labels[0].verdict, Verdict::A, "overall quality is the mean of the axis values");
}

#[test]
fn mistakes_flip_verdicts_at_the_given_rate_and_wording_varies() {
    let a = square(Peg::Right, 3.0, 1);
    let b = square(Peg::Left, 3.0, 3);
    let mut o = Oracle::new(
        TaskKind::BimodalSquare,
        OracleConfig { single: false, mistake_rate: 0.2, seed: 9, marks: 0.0, descriptive: false },
    );
    let mut flips = 0;
    let mut wordings = std::collections::BTreeSet::new();
    for _ in 0..500 {
        let l = o.label(&a.meta, &b.meta);
        flips += usize::from(l[1].verdict == Verdict::B);
        wordings.insert(l[1].axis.clone());
    }
    assert!((70..130).contains(&flips), "{flips}/500 flipped at rate 0.2");
    assert!(wordings.len() >= 3, "{wordings:?}");
}

#[test]
fn the_descriptive_annotator_types_sentences_and_groups_them_by_axis() {
    let a = square(Peg::Right, 3.0, 1);
    let b = square(Peg::Left, 2.0, 3);
    let plain = || Oracle::new(TaskKind::BimodalSquare, exact());
    let (mut short, mut long) =
        (plain(), Oracle::new(TaskKind::BimodalSquare, OracleConfig { descriptive: true, ..exact() }));
    let mut typed = std::collections::BTreeMap::<String, usize>::new();
    for _ in 0..300 {
        let (s, l) = (short.label(&a.meta, &b.meta), long.label(&a.meta, &b.meta));
        // Only the words change: the same verdicts in the same order.
        assert_eq!(s.iter().map(|x| x.verdict).collect::<Vec<_>>(), l.iter().map(|x| x.verdict).collect::<Vec<_>>());
        for x in l {
            *typed.entry(fpl_core::axes::normalize(&x.axis)).or_default() += 1;
        }
    }
    for axis in task_axes(TaskKind::BimodalSquare) {
        let own: Vec<&str> = axis.phrasings.iter().chain(axis.wordings).copied().collect();
        assert!(own.len() >= 3 * axis.phrasings.len(), "{}: {} wordings", axis.name, own.len());
        assert!(axis.wordings.iter().all(|w| typed.contains_key(*w)), "{}: {typed:?}", axis.name);
        // None is a held-out description of any axis.
        for t in task_axes(TaskKind::BimodalSquare).iter().chain(task_axes(TaskKind::ObjectRearrangement)) {
            assert!(own.iter().all(|w| !t.descriptions.contains(w)), "{} types a description", axis.name);
        }
    }
    let mut vocab: Vec<(String, usize)> = typed.into_iter().collect();
    vocab.push(("wobbly".into(), 1));
    let groups = fpl_core::oracle::confirmed_axes(TaskKind::BimodalSquare, &vocab);
    assert_eq!(groups.names(), ["speed", "right peg", "wobbly"]);
    assert_eq!(groups.axis_of("the quicker of the two"), Some(0));
    assert_eq!(groups.axis_of("the right post gets the nut"), Some(1));
    assert_eq!(groups.axes[0].phrasings.len(), 12);
}

#[test]
fn fpl_layout_round_trips_verdicts() {
    let pairs: Vec<PairRecord> = (0..4)
        .map(|i| PairRecord {
            id: format!("p-{i:06}"),
            annotator: "ann".into(),
            a: format!("demo-{i}"),
            b: "demo-9".into(),
            started_unix_ms: 100 + i,
            ended_unix_ms: 200 + i,
            labels: vec![
                fpl_core::data::AxisLabel {
                    axis: "speed".into(),
                    verdict: Verdict::A,
                    seconds: 1.25,
                    marks: Vec::new(),
                },
                fpl_core::data::AxisLabel {
                    axis: "placed it gently".into(),
                    verdict: [Verdict::B, Verdict::Equal][i as usize % 2],
                    seconds: 2.0,
                    marks: Vec::new(),
                },
            ],
            submission: String::new(),
            content: Vec::new(),
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let refs: Vec<&PairRecord> = pairs.iter().collect();
    export_fpl_layout(&refs, dir.path()).unwrap();
    let back = import_fpl_layout(dir.path()).unwrap();
    assert_eq!(back.len(), 4);
    for (x, y) in pairs.iter().zip(&back) {
        assert!(same_judgement(x, y), "{x:?} vs {y:?}");
        assert_eq!(x.id, y.id);
    }
    std::fs::write(dir.path().join("p-000000/preference.json"), r#"{"speed": "maybe"}"#).unwrap();
    let err = import_fpl_layout(dir.path()).unwrap_err().to_string();
    assert!(err.contains("p-000000/preference.json") && err.contains("maybe"), "{err}");
}
