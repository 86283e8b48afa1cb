//! The crate's one error type.

/// Everything that can go wrong in `msreg-robust`.
///
/// Variants carry the operation and the sizes or values involved, so a message alone tells a
/// user what to fix. Failing to find a consistent transform is *not* an error (see
/// [`msreg_geometry::ports::RobustEstimator`]); these are the inputs an estimator cannot work
/// with at all.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An operation needs at least `needed` correspondences (or points) and got `got`.
    #[error("{op}: needs at least {needed} correspondences, got {got}")]
    TooFewCorrespondences {
        /// The operation.
        op: &'static str,
        /// The minimum it needs.
        needed: usize,
        /// What it was given.
        got: usize,
    },
    /// A point cloud an operation needs is empty.
    #[error("{op}: the {which} cloud is empty")]
    EmptyCloud {
        /// The operation.
        op: &'static str,
        /// Which cloud (`"source"`, `"target"`).
        which: &'static str,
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
    /// The input does not determine the result (collinear or coincident points, zero total
    /// weight).
    #[error("{op}: degenerate input: {reason}")]
    Degenerate {
        /// The operation.
        op: &'static str,
        /// What makes it degenerate.
        reason: &'static str,
    },
    /// An input value is unusable (a non-finite coordinate, a negative weight).
    #[error("{op}: invalid {name} = {value}: {reason}")]
    InvalidInput {
        /// The operation.
        op: &'static str,
        /// The input.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// A configuration field is outside its valid range.
    #[error("invalid configuration: {name} = {value}: {reason}")]
    InvalidConfig {
        /// The field, qualified by its struct (`"RansacConfig::confidence"`).
        name: &'static str,
        /// Its value, formatted.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// An input needs an attribute (normals) that it does not carry.
    #[error("{op}: the input has no {attribute}")]
    MissingAttribute {
        /// The operation.
        op: &'static str,
        /// The attribute that is missing (`"target normals"`).
        attribute: &'static str,
    },
    /// An error from `msreg-geometry` (building a KD-tree, assembling matches).
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// At least `needed` matches (`MatchedPoints` itself guarantees finite coordinates and
/// `u32`-indexable lengths).
///
/// # Errors
/// [`Error::TooFewCorrespondences`], naming `op`.
pub(crate) fn check_matches(
    op: &'static str,
    matches: &msreg_geometry::MatchedPoints,
    needed: usize,
) -> Result<()> {
    let n = matches.len();
    if n < needed {
        return Err(Error::TooFewCorrespondences { op, needed, got: n });
    }
    Ok(())
}
