//! The baselines' pieces on real demos: return-to-go targets, the value function's advantage
//! (it must tell the right-peg demos, the successes, from the left-peg ones), and the AWR weights.
#![allow(clippy::unwrap_used, reason = "tests")]
#![allow(clippy::float_cmp, reason = "the return targets are whole numbers, exactly representable")]

use fpl_core::data::TaskKind;
use fpl_core::methods::advantage::{R_FAIL, ValueOptions, advantages, return_targets};
use fpl_core::methods::awr;
use fpl_core::methods::{Ask, EvalDefaults, Method, eval_target};
use fpl_core::sim::generate_demos;

#[test]
fn return_targets_follow_success_and_failure() {
    let demos = generate_demos(TaskKind::BimodalSquare, 6, 11, &|_| {}).unwrap();
    for e in &demos {
        let v = return_targets(e);
        assert_eq!(v.len(), e.meta.len + 1);
        if let Some(s) = e.meta.first_success_step {
            assert_eq!(v[0], -(s as f32));
            assert!(v[s..].iter().all(|x| *x == 0.0));
        } else {
            assert_eq!(v[e.meta.len - 1], R_FAIL);
            assert_eq!(v[0], R_FAIL - (e.meta.len - 1) as f32);
        }
    }
}

#[test]
fn value_function_fits_the_returns() {
    let demos = generate_demos(TaskKind::BimodalSquare, 24, 5, &|_| {}).unwrap();
    let fit = advantages(&demos, &ValueOptions::default()).unwrap();
    assert!(fit.r2 > 0.8, "value function R^2 {:.3}", fit.r2);
    for (e, a) in demos.iter().zip(&fit.per_episode) {
        assert_eq!(a.len(), e.meta.len);
        assert!(a.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn awr_weights_grow_with_the_score_and_are_clipped() {
    assert!(awr::weight(&[1.0, 0.5]) > awr::weight(&[0.0, 0.0]));
    assert!((awr::weight(&[0.0]) - 1.0).abs() < 1e-6);
    assert!((awr::weight(&[4.0, 4.0]) - awr::AWR_CLIP.exp()).abs() < 1e-4);
    assert!((awr::weight(&[-9.0]) - (-awr::AWR_CLIP).exp()).abs() < 1e-6);
}

#[test]
fn methods_parse_and_targets_pick_quantiles() {
    assert_eq!(Method::parse(" FPL ").unwrap(), Method::Fpl);
    let err = Method::parse("dagger").unwrap_err().to_string();
    assert!(err.contains("dagger") && err.contains("single-pref-pairs"), "{err}");
    let rows: Vec<Vec<f32>> = (0..11).map(|i| vec![i as f32, -(i as f32)]).collect();
    let deciles = EvalDefaults::default();
    let best = eval_target(&rows, 2, Ask::Best, Some(0), &deciles);
    let inv = eval_target(&rows, 2, Ask::Inverted, Some(0), &deciles);
    assert!(best.values[0] > 8.0 && best.values[1] > -2.5, "{best:?}");
    assert!(inv.values[0] < 2.0 && (inv.values[1] - best.values[1]).abs() < 1e-6, "{inv:?}");
    let single: Vec<Vec<f32>> = (0..11).map(|i| vec![i as f32]).collect();
    assert!(eval_target(&single, 1, Ask::Inverted, None, &deciles).values[0] < 2.0);
}
