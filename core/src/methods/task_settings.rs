//! Per-task training defaults (issue 27): the settings that `fpl policy train`, the Train view and
//! `fpl experiment` start from, one TOML file per task in `task_settings/`, compiled in, so the
//! defaults a user gets are the ones the results were made with. Each trained policy's
//! `training.json` names the file its settings came from.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::data::TaskKind;
use crate::policy::PolicyOptions;
use crate::reward::{Position, RewardOptions};
use crate::{Error, Result};

/// One task's file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSettings {
    pub task: String,
    pub policy: PolicyDefaults,
    pub reward: RewardDefaults,
    /// The `[eval]` table (absent: the upper and lower deciles, [`EvalDefaults::default`]).
    #[serde(default)]
    pub eval: EvalDefaults,
    /// `[method.<name>]` tables: one method's own values of the knobs `fpl experiment tune`
    /// chooses per method, over the `[policy]` table's.
    #[serde(default)]
    pub method: BTreeMap<String, PolicyKnobs>,
    /// The file's path in the repository (`training.json`'s `settings`); not in the file.
    #[serde(skip)]
    pub source: String,
}

/// The `[policy]` table: what [`TaskSettings::policy_options`] sets.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyDefaults {
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub cond_noise: f32,
    pub grip_timer: bool,
    pub clamp_inputs: bool,
    /// Sampling temperature of the trained policy (`PolicyConfig::temperature`; 1: none).
    pub temperature: f32,
    /// Guidance weight of the trained policy (`PolicyConfig::guidance`; absent: 1, none).
    #[serde(default = "one")]
    pub guidance: f32,
}

fn one() -> f32 {
    1.0
}

/// The policy knobs that are chosen per method (`fpl experiment tune`): a `[method.<name>]`
/// table of a task's file, or an experiment's grid point. An absent knob keeps the value below it.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyKnobs {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grip_timer: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_inputs: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guidance: Option<f32>,
}

impl PolicyKnobs {
    /// True when no knob is set.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// `p` with the knobs that are set.
    pub fn apply(&self, mut p: PolicyDefaults) -> PolicyDefaults {
        p.grip_timer = self.grip_timer.unwrap_or(p.grip_timer);
        p.clamp_inputs = self.clamp_inputs.unwrap_or(p.clamp_inputs);
        p.temperature = self.temperature.unwrap_or(p.temperature);
        p.guidance = self.guidance.unwrap_or(p.guidance);
        p
    }

    /// `other`'s knobs over these.
    pub fn over(&self, other: &Self) -> Self {
        Self {
            grip_timer: other.grip_timer.or(self.grip_timer),
            clamp_inputs: other.clamp_inputs.or(self.clamp_inputs),
            temperature: other.temperature.or(self.temperature),
            guidance: other.guidance.or(self.guidance),
        }
    }

    /// Checks the values that are set (the message names the knob).
    pub fn check(&self) -> Result<()> {
        self.temperature.map_or(Ok(()), crate::policy::check_temperature)?;
        self.guidance.map_or(Ok(()), crate::policy::check_guidance)
    }
}

/// The `[reward]` table: what [`TaskSettings::reward_options`] sets.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
#[allow(clippy::struct_excessive_bools, reason = "independent training switches, each measured")]
pub struct RewardDefaults {
    /// Train on Equal verdicts (soft label 1/2) instead of dropping them.
    pub ties: bool,
    /// The position code of the reward transformer's tokens.
    pub position: Position,
    /// The axis as a token at the head of the sequence too (`NetConfig::axis_token`).
    pub axis_token: bool,
    /// Refit on every pair after choosing the epoch count on the split (`RewardOptions::refit`).
    pub refit: bool,
    /// Keep the last epoch's weights instead of the best by validation accuracy.
    pub keep_last: bool,
}

/// How an evaluation asks a conditioned policy for "high" on an axis; "low" mirrors it. Both
/// read the conditioning values the policy was trained on.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetRule {
    /// Their `q` quantile (low: the `1 - q` quantile): a value some training episodes have.
    Quantile(f64),
    /// Their mean plus `s` standard deviations (low: minus): past the data's end if `s` is.
    Sigma(f64),
}

impl TargetRule {
    /// The value this rule asks for on an axis whose training conditioning is `col`, at its high
    /// or (`low`) its low end; 0 for an empty column.
    pub fn value(self, col: &[f32], low: bool) -> f32 {
        if col.is_empty() {
            return 0.0;
        }
        match self {
            Self::Quantile(q) => crate::policy::quantile(col, if low { 1.0 - q } else { q }),
            Self::Sigma(s) => {
                let n = col.len() as f64;
                let mean = col.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
                let var = col.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / n;
                let s = if low { -s } else { s };
                (mean + s * var.sqrt()) as f32
            }
        }
    }

    fn check(self) -> std::result::Result<(), String> {
        match self {
            Self::Quantile(q) if (0.5..=1.0).contains(&q) => Ok(()),
            Self::Quantile(q) => Err(format!("quantile {q}: give 0.5 to 1 (the high end; low is 1 - q)")),
            Self::Sigma(s) if (0.0..=f64::from(crate::policy::MAX_SIGMA)).contains(&s) => Ok(()),
            Self::Sigma(s) => Err(format!("sigma {s}: give 0 to {}", crate::policy::MAX_SIGMA)),
        }
    }
}

/// The `[eval]` table: what an evaluation asks a conditioned policy for
/// ([`crate::methods::eval_target`]; the experiment and `fpl eval --auto-target`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalDefaults {
    /// Every axis but the peg.
    pub target: TargetRule,
    /// The peg axis of a Bimodal Square policy with more than one axis.
    pub peg_target: TargetRule,
}

impl Default for EvalDefaults {
    /// The upper decile per axis (the lower one where the inverted task asks for low).
    fn default() -> Self {
        let q = TargetRule::Quantile(crate::policy::AUTO_QUANTILE);
        Self { target: q, peg_target: q }
    }
}

/// The text of `kind`'s data task's file (the inverted Square evaluation shares Bimodal Square's).
fn text_of(kind: TaskKind) -> &'static str {
    match kind.data_task() {
        TaskKind::ObjectRearrangement => include_str!("task_settings/object-rearrangement.toml"),
        TaskKind::Dataset => include_str!("task_settings/dataset.toml"),
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => include_str!("task_settings/bimodal-square.toml"),
    }
}

/// The settings of `kind`.
pub fn task_settings(kind: TaskKind) -> Result<TaskSettings> {
    let name = format!("core/src/methods/task_settings/{}.toml", kind.data_task().name());
    let mut s: TaskSettings =
        toml::from_str(text_of(kind)).map_err(|e| Error::Settings { file: name.clone(), problem: e.to_string() })?;
    if s.task != kind.data_task().name() {
        return Err(Error::Settings {
            file: name.clone(),
            problem: format!("task {:?}, not {}", s.task, kind.data_task()),
        });
    }
    let p = &s.policy;
    if p.steps == 0 || p.batch == 0 || p.lr.is_nan() || p.lr <= 0.0 || p.cond_noise.is_nan() || p.cond_noise < 0.0 {
        return Err(Error::Settings {
            file: name.clone(),
            problem: "steps, batch and lr must be positive, cond_noise at least 0".into(),
        });
    }
    crate::policy::check_temperature(p.temperature)
        .and(crate::policy::check_guidance(p.guidance))
        .map_err(|e| Error::Settings { file: name.clone(), problem: e.to_string() })?;
    for (field, rule) in [("target", s.eval.target), ("peg_target", s.eval.peg_target)] {
        rule.check().map_err(|e| Error::Settings { file: name.clone(), problem: format!("[eval] {field}: {e}") })?;
    }
    for (m, knobs) in &s.method {
        crate::methods::Method::parse(m)
            .map_err(|e| Error::Settings { file: name.clone(), problem: format!("[method.{m}]: {e}") })?;
        knobs.check().map_err(|e| Error::Settings { file: name.clone(), problem: format!("[method.{m}]: {e}") })?;
    }
    s.source = name;
    Ok(s)
}

impl TaskSettings {
    /// The `[policy]` table with `method`'s own `[method.<name>]` values over it.
    pub fn policy_of(&self, method: crate::methods::Method) -> PolicyDefaults {
        self.method.get(method.name()).map_or_else(|| self.policy.clone(), |k| k.apply(self.policy.clone()))
    }

    /// [`Self::policy_options`] for `method`: with its `[method.<name>]` values.
    pub fn policy_options_for(&self, method: crate::methods::Method) -> PolicyOptions {
        Self { policy: self.policy_of(method), ..self.clone() }.policy_options()
    }

    /// [`PolicyOptions::default`] with this task's `[policy]` values (no method's own).
    pub fn policy_options(&self) -> PolicyOptions {
        let p = &self.policy;
        let mut o = PolicyOptions { settings: Some(self.source.clone()), ..PolicyOptions::default() };
        o.train.steps = p.steps;
        o.train.batch = p.batch;
        o.train.lr = p.lr;
        o.train.cond_noise = p.cond_noise;
        o.grip_timer = p.grip_timer;
        o.clamp_inputs = p.clamp_inputs;
        o.temperature = p.temperature;
        o.guidance = p.guidance;
        o
    }

    /// `base` with this task's reward values.
    pub fn reward_options(&self, base: RewardOptions) -> RewardOptions {
        RewardOptions {
            ties: self.reward.ties,
            position: self.reward.position,
            axis_token: self.reward.axis_token,
            refit: self.reward.refit,
            keep_last: self.reward.keep_last,
            ..base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{TargetRule, task_settings};
    use crate::data::TaskKind;

    #[test]
    fn every_task_has_settings_that_set_the_options() {
        for kind in
            [TaskKind::BimodalSquare, TaskKind::BimodalSquareInverted, TaskKind::ObjectRearrangement, TaskKind::Dataset]
        {
            let s = task_settings(kind).unwrap();
            assert_eq!(s.task, kind.data_task().name());
            let o = s.policy_options();
            assert_eq!(o.train.steps, s.policy.steps);
            assert_eq!((o.grip_timer, o.clamp_inputs), (s.policy.grip_timer, s.policy.clamp_inputs));
            assert_eq!(o.temperature.to_bits(), s.policy.temperature.to_bits());
            assert_eq!(o.guidance.to_bits(), s.policy.guidance.to_bits());
            assert!(o.settings.unwrap().ends_with(&format!("{}.toml", s.task)));
            let r = s.reward_options(crate::reward::RewardOptions { epochs: 7, ..Default::default() });
            assert_eq!(
                (r.ties, r.position, r.axis_token, r.refit, r.keep_last, r.epochs),
                (s.reward.ties, s.reward.position, s.reward.axis_token, s.reward.refit, s.reward.keep_last, 7)
            );
        }
    }

    #[test]
    fn a_methods_own_table_overrides_the_policy_table_for_it_only() {
        use crate::methods::Method;
        let mut s = task_settings(TaskKind::BimodalSquare).unwrap();
        let text = "grip_timer = false\ntemperature = 1.0\n";
        s.method.insert("bc".into(), toml::from_str(text).unwrap());
        let bc = s.policy_options_for(Method::Bc);
        let fpl = s.policy_options_for(Method::Fpl);
        assert!(!bc.grip_timer && bc.temperature.to_bits() == 1f32.to_bits());
        assert_eq!(bc.clamp_inputs, s.policy.clamp_inputs, "an absent knob keeps the file's value");
        assert_eq!((fpl.grip_timer, fpl.temperature.to_bits()), (s.policy.grip_timer, s.policy.temperature.to_bits()));
        // Unknown knobs and out-of-range values are refused.
        assert!(toml::from_str::<super::PolicyKnobs>("grip = true").is_err());
        let bad: super::PolicyKnobs = toml::from_str("guidance = -1.0").unwrap();
        assert!(bad.check().is_err());
    }

    #[test]
    fn target_rules_read_the_training_conditioning() {
        let col: Vec<f32> = (0..11).map(|i| i as f32).collect();
        assert_eq!(TargetRule::Quantile(0.9).value(&col, false).to_bits(), 9f32.to_bits());
        assert_eq!(TargetRule::Quantile(0.9).value(&col, true).to_bits(), 1f32.to_bits());
        // Mean 5, population standard deviation sqrt(10).
        let sd = 10f32.sqrt();
        assert!((TargetRule::Sigma(2.0).value(&col, false) - (5.0 + 2.0 * sd)).abs() < 1e-5);
        assert!((TargetRule::Sigma(2.0).value(&col, true) - (5.0 - 2.0 * sd)).abs() < 1e-5);
        assert_eq!(TargetRule::Sigma(2.0).value(&[], false).to_bits(), 0f32.to_bits());
        assert!(TargetRule::Quantile(0.2).check().is_err() && TargetRule::Sigma(9.0).check().is_err());
        let s: super::EvalDefaults =
            toml::from_str("target = { sigma = 2.0 }\npeg_target = { quantile = 0.9 }").unwrap();
        assert_eq!((s.target, s.peg_target), (TargetRule::Sigma(2.0), TargetRule::Quantile(0.9)));
    }
}
