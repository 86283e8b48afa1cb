//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `msreg-bench`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A text file is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file (or the name given for parsed text).
        path: PathBuf,
        /// The 1-based line of the fault.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An argument of a metric is invalid (empty input, mismatched lengths, a bad threshold).
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// The argument.
        what: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// A dataset folder or one of its files does not follow the dataset's layout (a root
    /// that is not a folder, an undecodable depth image).
    #[error("{}: {message}", path.display())]
    Dataset {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A picture cannot be drawn (empty clouds, empty layout).
    #[error("render: {0}")]
    Render(String),
    /// A geometric value is invalid (e.g. a matrix that is not a rigid transform).
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
