//! The typed values of the command line's flags (clap parses them and lists them in `--help`;
//! nothing is matched by hand), each with the library value it stands for.

use fpl_core::data::{PrefsFormat, TaskKind};
use fpl_core::methods::Method;
use fpl_core::reward::Conditioning;

/// `--task`: one of the simulated tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TaskArg {
    BimodalSquare,
    BimodalSquareInverted,
    ObjectRearrangement,
}

impl TaskArg {
    pub fn kind(self) -> TaskKind {
        match self {
            Self::BimodalSquare => TaskKind::BimodalSquare,
            Self::BimodalSquareInverted => TaskKind::BimodalSquareInverted,
            Self::ObjectRearrangement => TaskKind::ObjectRearrangement,
        }
    }
}

/// `fpl experiment --task`: every task of the paper's table, or one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExperimentTask {
    All,
    BimodalSquare,
    ObjectRearrangement,
}

impl ExperimentTask {
    pub fn kinds(self) -> Vec<TaskKind> {
        match self {
            Self::All => vec![TaskKind::BimodalSquare, TaskKind::ObjectRearrangement],
            Self::BimodalSquare => vec![TaskKind::BimodalSquare],
            Self::ObjectRearrangement => vec![TaskKind::ObjectRearrangement],
        }
    }
}

/// A `--method` / `--methods` value among `methods`: clap lists them in `--help`, each with
/// what it trains on, and parses each into its [`Method`].
pub fn method_parser(methods: &'static [Method]) -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(methods.iter().map(|m| PossibleValue::new(m.name()).help(m.summary())))
        .try_map(|text| Method::parse(&text))
}

/// `fpl demos --mix`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MixArg {
    /// Every grasped object ends in its own compartment (the experiment's mix until issue 26).
    Placed,
    /// Object Rearrangement also drops objects in transit, puts them into the other compartment
    /// or back where they were (per object 15%, 10%, 5%).
    Handling,
}

impl MixArg {
    pub fn mix(self) -> fpl_core::sim::expert::DemoMix {
        match self {
            Self::Placed => fpl_core::sim::expert::DemoMix::Placed,
            Self::Handling => fpl_core::sim::expert::DemoMix::Handling,
        }
    }
}

/// `fpl experiment --split`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SplitArg {
    /// Data seeds 0, 1, ...: for choosing settings.
    Dev,
    /// Data seeds 1000, 1001, ...: for the reported table only.
    Test,
}

impl SplitArg {
    pub fn split(self) -> fpl_core::data::Split {
        match self {
            Self::Dev => fpl_core::data::Split::Dev,
            Self::Test => fpl_core::data::Split::Test,
        }
    }
}

/// `fpl reward train --position`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PositionArg {
    /// The transformer's sinusoids 16 times slower: no period within an event (Bimodal Square).
    Slow16,
    /// 64 times slower: no period shorter than an episode (Object Rearrangement).
    Slow,
}

impl PositionArg {
    pub fn position(self) -> fpl_core::reward::Position {
        match self {
            Self::Slow16 => fpl_core::reward::Position::Slow16,
            Self::Slow => fpl_core::reward::Position::Slow,
        }
    }
}

/// `fpl reward train --mode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// The axis text's embedding (any phrasing scores).
    Text,
    /// One learned head per policy axis.
    Heads,
}

impl ModeArg {
    pub fn conditioning(self) -> Conditioning {
        match self {
            Self::Text => Conditioning::Text,
            Self::Heads => Conditioning::Heads,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Text => "text",
            Self::Heads => "heads",
        }
    }
}

/// `fpl prefs export --format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// The FPL reference layout, a folder per pair.
    Fpl,
    /// One row per (pair, axis label).
    Csv,
    /// A parquet table keyed by the dataset's episode indices, with the current reward model's
    /// standardised scores (imported projects).
    Lerobot,
}

impl FormatArg {
    /// The core's format, or None for `lerobot` (written by `fpl_core::dataset::export`).
    pub fn format(self) -> Option<PrefsFormat> {
        match self {
            Self::Fpl => Some(PrefsFormat::Fpl),
            Self::Csv => Some(PrefsFormat::Csv),
            Self::Lerobot => None,
        }
    }
}

/// `fpl import --from`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DatasetArg {
    /// A robomimic HDF5 file (`data/demo_N/...`).
    Robomimic,
    /// A LeRobot dataset folder (v2.1 or v3.0 layout).
    Lerobot,
}

impl DatasetArg {
    pub fn format(self) -> fpl_core::dataset::Format {
        match self {
            Self::Robomimic => fpl_core::dataset::Format::Robomimic,
            Self::Lerobot => fpl_core::dataset::Format::Lerobot,
        }
    }
}

/// `fpl policy train --net`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NetKind {
    Mlp,
    Transformer,
}

#[cfg(test)]
mod tests {
    use clap::{Arg, Command};

    /// A flag of each kind refuses a value it does not know and lists the ones it does.
    #[test]
    fn an_unknown_value_is_refused_with_the_known_ones() {
        fn refused<E: clap::ValueEnum + Clone + Send + Sync + 'static>(bad: &str, known: &[&str]) {
            let cmd = Command::new("fpl").arg(Arg::new("x").long("x").value_parser(clap::value_parser!(E)));
            let err = cmd.try_get_matches_from(["fpl", "--x", bad]).unwrap_err().to_string();
            for k in known {
                assert!(err.contains(k), "{err}");
            }
        }
        refused::<super::TaskArg>(
            "peg-in-hole",
            &["bimodal-square", "bimodal-square-inverted", "object-rearrangement"],
        );
        refused::<super::ModeArg>("bogus", &["text", "heads"]);
        refused::<super::FormatArg>("xml", &["fpl", "csv", "lerobot"]);
        refused::<super::ExperimentTask>("square", &["all", "bimodal-square", "object-rearrangement"]);
        // A method flag lists every method it takes: the policy's eight, the experiment's seven.
        for (methods, oracle) in
            [(&fpl_core::methods::Method::ALL[..], true), (&fpl_core::methods::Method::TABLE[..], false)]
        {
            let cmd = Command::new("fpl").arg(Arg::new("m").long("m").value_parser(super::method_parser(methods)));
            let err = cmd.clone().try_get_matches_from(["fpl", "--m", "dpo"]).unwrap_err().to_string();
            assert!(err.contains("fpl") && err.contains("weighted-regression") && err.contains("filtered-bc"), "{err}");
            assert_eq!(err.contains("oracle"), oracle, "{err}");
            let m = cmd.try_get_matches_from(["fpl", "--m", "advantage-conditioning"]).unwrap();
            assert_eq!(
                m.get_one::<fpl_core::methods::Method>("m"),
                Some(&fpl_core::methods::Method::AdvantageConditioning)
            );
        }
    }
}
