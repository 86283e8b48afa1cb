//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `msreg-geometry`.
///
/// Variants carry the operation or file and the sizes involved, so a message alone tells a
/// user what to fix.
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
    /// [`crate::io::limits`]).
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
    /// An operation needs at least `needed` points (or items) and got `got`.
    #[error("{op}: needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// The operation.
        op: &'static str,
        /// The minimum it needs.
        needed: usize,
        /// What it was given.
        got: usize,
    },
    /// Two inputs that must have the same length do not.
    #[error("{op}: length mismatch: {what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// The operation.
        op: &'static str,
        /// Which input is off.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it must have.
        expected: usize,
    },
    /// A parameter is outside its valid range.
    #[error("{op}: invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The operation.
        op: &'static str,
        /// The parameter.
        name: &'static str,
        /// Its value, formatted.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// An input needs an attribute (normals, colours) that it does not carry.
    #[error("{op}: the input has no {attribute}")]
    MissingAttribute {
        /// The operation.
        op: &'static str,
        /// The attribute that is missing.
        attribute: &'static str,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
