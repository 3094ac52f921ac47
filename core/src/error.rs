//! The library's error type: every variant names what failed and, where there is one, the file.

use std::path::PathBuf;

/// Errors of `fpl-core`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    /// A file exists but its content is not what it should be.
    #[error("{path}: {problem}")]
    BadFile { path: PathBuf, problem: String },
    /// A required asset (model weights, MuJoCo library) is not installed.
    #[error("{what} not found at {path}: run scripts/setup.sh")]
    MissingAsset { what: &'static str, path: PathBuf },
    /// A tensor operation failed.
    #[error("tensor: {0}")]
    Candle(candle_core::Error),
    /// The simulator rejected a model or a call.
    #[error("simulator: {0}")]
    Sim(String),
    /// Recording to Rerun failed.
    #[error("rerun: {0}")]
    Record(String),
    /// The project has no confirmed policy axes, which a reward model and its scores need: the
    /// caller can send the user to confirm them (`fpl axes --confirm`, the Data view).
    #[error("{project}: no policy axes confirmed yet (fpl axes --confirm)")]
    NoPolicyAxes { project: PathBuf },
    /// The caller asked a long job to stop; nothing it would have saved was saved.
    #[error("cancelled {0}; nothing was saved")]
    Cancelled(String),
    /// A value could not be encoded for writing: `what` is the file (or format) it was for.
    #[error("{what}: {err}")]
    Encode { what: String, err: String },
    /// The project has no reward model yet: the caller can send the user to train one.
    #[error("{project}: no reward model trained yet (fpl reward train)")]
    NoRewardModel { project: PathBuf },
    /// There is nothing to train on (no labelled pairs, no episodes): the caller can send the
    /// user to label or to generate demos.
    #[error("{0}")]
    NothingToTrain(String),
    /// An episode a call names is not among the project's.
    #[error("episode '{id}' is not in the project")]
    UnknownEpisode { id: String },
    /// A saved model or policy does not fit what it is asked to do (its axes, its conditioning,
    /// the task, its own configuration): `what` names it.
    #[error("{what}: {problem}")]
    Model { what: String, problem: String },
    /// An episode's data does not fit (its dimensions, its conditioning, its observations).
    #[error("episode {id}: {problem}")]
    Episode { id: String, problem: String },
    /// Training diverged; nothing was saved. The caller can suggest a lower learning rate.
    #[error("{0}")]
    Diverged(String),
    /// A settings file (a task's, a tuning grid) is wrong: `file` names it.
    #[error("{file}: {problem}")]
    Settings { file: String, problem: String },
    /// An experiment folder does not hold what this run needs (no plan, another version's plan,
    /// other settings): `out` is the folder.
    #[error("{out}: {problem}")]
    Experiment { out: PathBuf, problem: String },
    /// A command-line value that cannot be used (too few seeds, no method, a bad shard): the
    /// command line reports it as a usage error.
    #[error("{0}")]
    Usage(String),
    /// Settings are being chosen on a test seed, which the dev/test protocol forbids.
    #[error(
        "{what}: data seed {seed} is a test seed ({}..{}); settings are chosen on dev seeds ({}..{}) only, test seeds \
         are for the reported table",
        crate::data::TEST_SEEDS.start,
        crate::data::TEST_SEEDS.end,
        crate::data::DEV_SEEDS.start,
        crate::data::DEV_SEEDS.end
    )]
    TestSeed { what: String, seed: u64 },
    /// An invariant of the code itself broke: a bug, never the user's input.
    #[error("internal: {0}")]
    Internal(&'static str),
    /// A caller passed an argument that cannot be used (a message for a person to read).
    #[error("{0}")]
    Invalid(String),
}

/// `Result` with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), err: source }
    }

    /// A value that could not be encoded for `what` (a file, a format).
    pub fn encode(what: impl std::fmt::Display, err: impl std::fmt::Display) -> Self {
        Self::Encode { what: what.to_string(), err: err.to_string() }
    }

    /// A model or policy (`what`) that does not fit what it is asked to do.
    pub fn model(what: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Model { what: what.into(), problem: problem.into() }
    }

    /// An episode whose data does not fit.
    pub fn episode(id: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Episode { id: id.into(), problem: problem.into() }
    }

    /// A file whose content is wrong, with a readable reason.
    pub fn bad_file(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        Self::BadFile { path: path.into(), problem: problem.into() }
    }
}

// Not `#[from]`: that would also make it the `source`, and error chains would print it twice.
impl From<candle_core::Error> for Error {
    fn from(e: candle_core::Error) -> Self {
        Self::Candle(e)
    }
}
