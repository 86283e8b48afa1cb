//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong drawing or saving a chart or a picture.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be written (or its folder created).
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A chart cannot be laid out (empty, a non-finite value, mismatched lengths, a
    /// non-positive axis maximum, a histogram without values or bins).
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// What is invalid (`chart`, `histogram`).
        what: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// A picture cannot be drawn (empty clouds, empty layout).
    #[error("render: {0}")]
    Render(String),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
