//! The paper's methods as recipes over one project's episodes and one policy class (paper
//! section 5, appendix "Baselines"): what each trains on, how it conditions or weights the
//! samples, and where it is evaluated.
//!
//! | method | episodes | conditioning / weight |
//! |---|---|---|
//! | BC | demos | none |
//! | Filtered BC | demos + successful rollouts | none |
//! | Weighted Regression | every episode | weight exp(mean standardised axis score), see [`awr`] |
//! | Advantage Conditioning | every episode | per-step advantage from a success value function, see [`advantage`] |
//! | Single Preference (matching pairs / comparisons) | every episode | one "overall quality" score |
//! | FPL | every episode | the standardised score of every policy axis |
//! | Oracle (not in the table) | every episode | the simulator's true axis values |
//!
//! The two Single Preference methods are the FPL recipe on a project whose labels came from the
//! single-preference oracle; they differ only in how many pairs were labelled.

pub mod advantage;
pub mod awr;
mod recipes;
mod task_settings;

pub use recipes::{bc_recipe, filtered_bc_recipe, fpl_recipe, load_all, oracle_recipe};
pub use task_settings::{EvalDefaults, PolicyDefaults, PolicyKnobs, TargetRule, TaskSettings, task_settings};

use crate::Result;
use crate::data::Project;
pub use crate::policy::{Labels, Method};
use crate::policy::{Recipe, Target};

/// The recipe of `method` on `project` (whose labels and reward model fit the method).
pub fn recipe(project: &Project, method: Method) -> Result<Recipe> {
    let mut r = match method {
        Method::Bc => bc_recipe(project)?,
        Method::FilteredBc => filtered_bc_recipe(project)?,
        Method::WeightedRegression => awr::recipe(project)?,
        Method::AdvantageConditioning => advantage::recipe(project, &advantage::ValueOptions::default())?,
        Method::SinglePrefPairs | Method::SinglePrefComparisons | Method::Fpl => fpl_recipe(project)?,
        Method::Oracle => oracle_recipe(project)?,
    };
    r.method = method;
    Ok(r)
}

/// What a conditioned policy is asked for in an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ask {
    /// High on every axis (the task's normal success: fast, right peg; every rearrangement axis).
    Best,
    /// Bimodal Square inverted: fast and the LEFT peg. A one-dimensional conditioning cannot name
    /// the peg; such a method is asked for the low end of its one axis (the reference's z_neg).
    Inverted,
}

/// The evaluation target of a conditioned policy: per axis, `rules`' value for the conditioning
/// values it was trained on (`train_cond`, one row per sample or episode). `peg_axis` is the
/// index of the axis that measures "right peg", when the policy has one: it takes
/// `rules.peg_target`, and the inverted ask lowers it alone; a policy without one is asked for
/// the low end of every axis there (the reference's z_neg).
pub fn eval_target(
    train_cond: &[Vec<f32>],
    n_axes: usize,
    ask: Ask,
    peg_axis: Option<usize>,
    rules: &EvalDefaults,
) -> Target {
    let peg = peg_axis.filter(|&i| n_axes > 1 && i < n_axes);
    let values = (0..n_axes)
        .map(|a| {
            let col: Vec<f32> = train_cond.iter().filter_map(|r| r.get(a).copied()).collect();
            let rule = if peg == Some(a) { rules.peg_target } else { rules.target };
            let low = ask == Ask::Inverted && (peg.is_none() || peg == Some(a));
            rule.value(&col, low)
        })
        .collect();
    Target { values }
}

impl Method {
    /// Whether the method's policy is conditioned (and so has a target to evaluate at).
    pub fn conditioned(self) -> bool {
        !matches!(self, Self::Bc | Self::FilteredBc | Self::WeightedRegression)
    }
}

#[cfg(test)]
mod tests {
    use super::{Ask, EvalDefaults, TargetRule, eval_target};

    /// Bimodal Square's rules: the peg axis takes its deciles and the inverted ask lowers it
    /// alone; the other axis sits at mean + 2 sd; a one-axis policy is lowered whole.
    #[test]
    fn the_target_rules_apply_per_axis_and_the_inverted_ask_lowers_the_peg() {
        // Axis 0 the peg (0..9: deciles 8 and 1), axis 1 speed (-1, +1, ...: mean 0, sd 1).
        let rows: Vec<Vec<f32>> = (0..10).map(|i| vec![i as f32, if i % 2 == 0 { -1.0 } else { 1.0 }]).collect();
        let rules = EvalDefaults { target: TargetRule::Sigma(2.0), peg_target: TargetRule::Quantile(0.9) };
        let near = |a: &[f32], b: &[f32]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
        let best = eval_target(&rows, 2, Ask::Best, Some(0), &rules).values;
        assert!(near(&best, &[8.0, 2.0]), "{best:?}");
        let inv = eval_target(&rows, 2, Ask::Inverted, Some(0), &rules).values;
        assert!(near(&inv, &[1.0, 2.0]), "{inv:?}");
        let one: Vec<Vec<f32>> = rows.iter().map(|r| vec![r[1]]).collect();
        assert!(near(&eval_target(&one, 1, Ask::Inverted, None, &rules).values, &[-2.0]));
        assert!(near(&eval_target(&one, 1, Ask::Best, Some(0), &rules).values, &[2.0]), "one axis is never the peg");
        let deciles = eval_target(&rows, 2, Ask::Inverted, Some(0), &EvalDefaults::default()).values;
        assert!(near(&deciles, &[1.0, 1.0]), "{deciles:?}");
    }
}
