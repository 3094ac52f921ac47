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
    /// A caller passed an argument that cannot be used.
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
