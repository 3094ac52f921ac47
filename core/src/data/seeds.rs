//! The two named ranges of data seeds (the experimental protocol). A data seed fixes a project's
//! demos, its labels, its reward model and its policies' training. Settings are chosen on **dev**
//! seeds only: every tuning command's default, and the only split `fpl experiment tune`,
//! `fpl policy eval-grid` and checkpoint selection accept. The **test** seeds are used only for
//! the reported table (`fpl experiment --split test`); no setting was ever chosen on them. The
//! acceptance tests use [`ACCEPTANCE_SEED`], a test seed outside the table's first hundred.

use std::ops::Range;

use serde::{Deserialize, Serialize};

/// Dev seeds: 0 to 999.
pub const DEV_SEEDS: Range<u64> = 0..1000;
/// Test seeds: 1000 to 1999.
pub const TEST_SEEDS: Range<u64> = 1000..2000;
// The two ranges never overlap (checked when the crate compiles).
const _: () = assert!(DEV_SEEDS.end <= TEST_SEEDS.start);

/// The data seed of the acceptance tests: in the test range, never an experiment's (an experiment
/// of fewer than 500 seeds per task uses 1000 to 1499), never tuned on.
pub const ACCEPTANCE_SEED: u64 = 1500;

/// A named range of data seeds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Seeds for choosing settings (what experiment folders saved before the split ran on).
    #[default]
    Dev,
    /// Seeds for the reported table only.
    Test,
}

impl Split {
    /// "dev" or "test".
    pub fn name(self) -> &'static str {
        match self {
            Self::Dev => "dev",
            Self::Test => "test",
        }
    }

    /// The split's seed range.
    pub fn range(self) -> Range<u64> {
        match self {
            Self::Dev => DEV_SEEDS,
            Self::Test => TEST_SEEDS,
        }
    }

    /// The `i`-th data seed of the split (the experiment's seed `i`).
    pub fn seed(self, i: usize) -> u64 {
        self.range().start + i as u64
    }

    /// The split `seed` belongs to (None: outside both ranges).
    pub fn of(seed: u64) -> Option<Self> {
        [Self::Dev, Self::Test].into_iter().find(|s| s.range().contains(&seed))
    }

    /// An error when `seed` is a test seed: `what` (a command that chooses settings) must not see
    /// it. The message names the seed and the rule.
    pub fn refuse_test(seed: u64, what: &str) -> crate::Result<()> {
        if Self::of(seed) == Some(Self::Test) {
            return Err(crate::Error::TestSeed { what: what.to_owned(), seed });
        }
        Ok(())
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::{ACCEPTANCE_SEED, DEV_SEEDS, Split, TEST_SEEDS};

    #[test]
    fn the_two_ranges_are_disjoint_and_named() {
        assert!(!TEST_SEEDS.contains(&(DEV_SEEDS.end - 1)) && !DEV_SEEDS.contains(&TEST_SEEDS.start));
        assert_eq!(Split::of(0), Some(Split::Dev));
        assert_eq!(Split::of(999), Some(Split::Dev));
        assert_eq!(Split::of(1000), Some(Split::Test));
        assert_eq!(Split::of(2000), None);
        assert_eq!((Split::Dev.seed(2), Split::Test.seed(2)), (2, 1002));
        assert_eq!(Split::of(ACCEPTANCE_SEED), Some(Split::Test));
        assert!(Split::refuse_test(3, "tune").is_ok());
        let e = Split::refuse_test(1001, "fpl policy eval-grid").unwrap_err().to_string();
        assert!(e.contains("1001") && e.contains("test seed"), "{e}");
    }
}
