//! The methods a policy is trained with, by name: the paper's table's seven and the oracle. The
//! recipes that build each one's training data are in the `methods` module; the name lives here,
//! beside the policy config that records it.

use crate::{Error, Result};

/// One of the compared methods. Files and the command line spell it as [`Method::name`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Bc,
    FilteredBc,
    WeightedRegression,
    AdvantageConditioning,
    SinglePrefPairs,
    SinglePrefComparisons,
    Fpl,
    /// Conditioned on the simulator's ground-truth axis values: a ceiling for FPL on a simulated
    /// project, trained from the command line and the Train view, not a column of the table.
    Oracle,
}

impl Method {
    /// The compared methods, in the paper's table order.
    pub const TABLE: [Self; 7] = [
        Self::Bc,
        Self::FilteredBc,
        Self::WeightedRegression,
        Self::AdvantageConditioning,
        Self::SinglePrefPairs,
        Self::SinglePrefComparisons,
        Self::Fpl,
    ];

    /// Every method a policy can be trained with: the table's and the oracle.
    pub const ALL: [Self; 8] = {
        let mut all = [Self::Oracle; 8];
        let mut i = 0;
        while i < Self::TABLE.len() {
            all[i] = Self::TABLE[i];
            i += 1;
        }
        all
    };

    /// The command-line and file name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bc => "bc",
            Self::FilteredBc => "filtered-bc",
            Self::WeightedRegression => "weighted-regression",
            Self::AdvantageConditioning => "advantage-conditioning",
            Self::SinglePrefPairs => "single-pref-pairs",
            Self::SinglePrefComparisons => "single-pref-comparisons",
            Self::Fpl => "fpl",
            Self::Oracle => "oracle",
        }
    }

    /// The name the paper's tables use.
    pub fn label(self) -> &'static str {
        match self {
            Self::Bc => "BC",
            Self::FilteredBc => "Filtered BC",
            Self::WeightedRegression => "Weighted Regression",
            Self::AdvantageConditioning => "Advantage Conditioning",
            Self::SinglePrefPairs => "Single Preference (matching pairs)",
            Self::SinglePrefComparisons => "Single Preference (matching comparisons)",
            Self::Fpl => "FPL",
            Self::Oracle => "Oracle",
        }
    }

    /// What the method trains on, in a line (the command line's help).
    pub fn summary(self) -> &'static str {
        match self {
            Self::Bc => "the demos, unconditioned",
            Self::FilteredBc => "the demos and the successful rollouts, unconditioned",
            Self::WeightedRegression => "every episode, weighted by exp(its mean standardised axis score)",
            Self::AdvantageConditioning => "every episode, conditioned on a success value function's advantage",
            Self::SinglePrefPairs | Self::SinglePrefComparisons => {
                "FPL's recipe, for a project labelled on one overall-quality axis"
            }
            Self::Fpl => "every episode, conditioned on the reward model's axis scores",
            Self::Oracle => "every episode, conditioned on the simulator's true axis values",
        }
    }

    /// Parses a method name; the error lists the known ones.
    pub fn parse(text: &str) -> Result<Self> {
        let t = text.trim().to_lowercase();
        Self::ALL.into_iter().find(|m| m.name() == t).ok_or_else(|| {
            Error::Invalid(format!(
                "unknown method '{}' (known: {})",
                text.trim(),
                Self::ALL.map(Self::name).join(", ")
            ))
        })
    }

    /// Whether the method's project needs a reward model (and which labels it is trained on).
    pub fn labels(self) -> Labels {
        match self {
            Self::Bc | Self::FilteredBc | Self::AdvantageConditioning | Self::Oracle => Labels::None,
            Self::WeightedRegression | Self::Fpl => Labels::MultiAxis,
            Self::SinglePrefPairs => Labels::Single { match_comparisons: false },
            Self::SinglePrefComparisons => Labels::Single { match_comparisons: true },
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The preference labels a method's reward model learns from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Labels {
    None,
    /// One verdict per axis per pair (the FPL oracle).
    MultiAxis,
    /// One "overall quality" verdict per pair: as many pairs as FPL, or (`match_comparisons`)
    /// as many comparisons as FPL has labels (K times the pairs).
    Single {
        match_comparisons: bool,
    },
}
