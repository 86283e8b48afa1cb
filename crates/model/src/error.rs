//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `msreg-model`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A model configuration is invalid (unknown field, zero width, no grid, …).
    #[error("invalid model configuration: {0}")]
    Config(String),
    /// A configuration file could not be parsed.
    #[error("cannot parse model configuration {path}: {source}")]
    ConfigParse {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said.
        source: toml::de::Error,
    },
    /// A weight file does not fit the configuration it claims (or is asked to load into).
    #[error("weights {path} do not fit the model: {detail}")]
    WeightsMismatch {
        /// The weight file.
        path: PathBuf,
        /// Which tensor and which shapes.
        detail: String,
    },
    /// A weight or checkpoint file is not a usable safetensors file.
    #[error("cannot read model file {path}: {detail}")]
    BadModelFile {
        /// The file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// The input cannot be described (empty cloud, non-finite coordinates, too few voxels).
    #[error("invalid input: {0}")]
    Input(String),
    /// A training batch or pair is unusable.
    #[error("training: {0}")]
    Training(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An error raised by the sparse-convolution engine.
    #[error(transparent)]
    SparseConv(#[from] msreg_sparse_conv::Error),
    /// An error raised by candle.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// An error raised by the geometry crate.
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
