//! The crate's one error type.

/// Everything that can go wrong in `msreg-geometry`.
///
/// Variants carry the operation and the sizes or values involved, so a message alone tells a
/// user what to fix. Files are not the domain's business: reading and writing them, and their
/// errors, are `msreg-io`'s.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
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
