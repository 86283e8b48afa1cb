//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing a file in `msreg-io`.
///
/// Variants carry the file and the sizes involved, so a message alone tells a user what to
/// fix; an invalid value met on the way (a mesh index out of range, a zero point count) is a
/// [`msreg_geometry::Error`], as it is wherever the domain types are built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused a read or a write.
    #[error("{path}: {source}")]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file's content does not follow its format.
    #[error("{path}: {message}")]
    Parse {
        /// The file being parsed (`<memory>` for in-memory input).
        path: PathBuf,
        /// What is wrong, and where (line or byte offset) when known.
        message: String,
    },
    /// A file uses a format or a feature of a format that msreg does not read.
    #[error("{path}: unsupported: {message}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is not supported.
        message: String,
    },
    /// An input is larger than a limit that bounds the memory a reader may allocate (see
    /// [`crate::limits`]).
    #[error("{path}: {what} is {size} bytes, over the limit of {limit} bytes")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What is too large (the file, its decompressed content, ...).
        what: &'static str,
        /// Its size, bytes (for a stream cut off at the limit, the limit plus one).
        size: u64,
        /// The limit, bytes.
        limit: u64,
    },
    /// A value is invalid for a domain type (a mesh index out of range, a non-positive
    /// sample count).
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
