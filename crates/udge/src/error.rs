//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `msreg-udge`.
///
/// Variants name the operation and the sizes involved, so that a message alone tells a user
/// what to change (a crop too small for the scan, a `min_points` the scan cannot reach).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A geometric operation failed.
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
    /// A point-cloud, mesh or pose file could not be read, parsed or written.
    #[error(transparent)]
    File(#[from] msreg_io::Error),
    /// A file or folder could not be listed or read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A configuration file is not valid TOML or does not have the expected fields.
    #[error("{name}: {message}")]
    ConfigParse {
        /// The file (or preset) name.
        name: String,
        /// What the TOML parser said.
        message: String,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid {field} = {value}: {reason}")]
    InvalidConfig {
        /// The parameter, as a path in the configuration (`pairs.min_points`).
        field: String,
        /// Its value, formatted.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// An operation was given a cloud without any point.
    #[error("{op}: the input cloud is empty")]
    EmptyCloud {
        /// The operation.
        op: &'static str,
    },
    /// A transform removed every point (a crop that missed the cloud, a dropout sphere
    /// larger than the scan).
    #[error("{op}: no point left out of {input} (the transform removed everything)")]
    NothingLeft {
        /// The transform.
        op: &'static str,
        /// Points it was given.
        input: usize,
    },
    /// Pair synthesis gave up: no attempt found enough positive pairs.
    #[error(
        "pair synthesis: best of {attempts} attempts found {best} positive pairs, \
         {needed} needed (the crops overlap too little for `min_points`; lower it or enlarge \
         the crops)"
    )]
    TooFewPairs {
        /// Attempts made (`pairs.max_attempts`).
        attempts: usize,
        /// Most pairs one attempt found.
        best: usize,
        /// `pairs.min_points`.
        needed: usize,
    },
    /// A transform needs the sensor position and the cloud does not carry one.
    #[error("{op}: the cloud has no sensor position (give the source a `SensorPosition`)")]
    NoSensor {
        /// The transform.
        op: &'static str,
    },
    /// A folder holds no file a source can use.
    #[error("{path}: {what}")]
    NoData {
        /// The folder or list.
        path: PathBuf,
        /// What was looked for.
        what: String,
    },
    /// A pair index past the source's length.
    #[error("pair index {index} out of range (the source has {len})")]
    IndexOutOfRange {
        /// The index asked for.
        index: usize,
        /// The source's length.
        len: usize,
    },
    /// A supervised pair overlaps less than the configured minimum.
    #[error("pair {pair}: overlap {overlap:.3} is not above the minimum {min:.3}")]
    InsufficientOverlap {
        /// The pair, as `scene i-j`.
        pair: String,
        /// Matched source points / source points.
        overlap: f64,
        /// `min_overlap_ratio`.
        min: f64,
    },
    /// A scan's pairs could not be made (the file named, as a folder of scans may hold a
    /// file that reads as a tiny cloud, e.g. a pose matrix in a `.txt`).
    #[error("scan {path}: {source}")]
    Scan {
        /// The scan file.
        path: PathBuf,
        /// Why.
        source: Box<Error>,
    },
    /// A pair source failed inside the loader.
    #[error("pair {index} (epoch {epoch}): {source}")]
    Source {
        /// The epoch.
        epoch: usize,
        /// The pair index.
        index: usize,
        /// The source's error.
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// The loader's worker thread stopped without finishing (it panicked).
    #[error("the loader's worker thread stopped unexpectedly")]
    WorkerDied,
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// An [`Error::InvalidConfig`] for `field`.
pub(crate) fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    reason: &'static str,
) -> Error {
    Error::InvalidConfig { field: field.into(), value: value.to_string(), reason }
}
