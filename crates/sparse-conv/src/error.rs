//! The crate's one error type.

/// Everything that can go wrong in `msreg-sparse-conv`.
///
/// Variants carry the operation and the sizes involved so that a failure deep inside a
/// network names the layer input that caused it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A voxel coordinate cannot be packed into a 64-bit key.
    #[error(
        "voxel coordinate (batch {batch}, {x}, {y}, {z}) is outside the packable range \
         (batch 0..{max_batch}, each axis in -{max_abs}..{max_abs})"
    )]
    CoordinateOutOfRange {
        /// Batch index of the offending voxel.
        batch: i32,
        /// x coordinate in voxels.
        x: i32,
        /// y coordinate in voxels.
        y: i32,
        /// z coordinate in voxels.
        z: i32,
        /// Exclusive upper bound on the batch index.
        max_batch: i32,
        /// Exclusive bound on the absolute value of each axis.
        max_abs: i32,
    },
    /// The same voxel occurs twice in one coordinate list.
    #[error("duplicate voxel coordinate (batch {batch}, {x}, {y}, {z})")]
    DuplicateCoordinate {
        /// Batch index of the duplicated voxel.
        batch: i32,
        /// x coordinate in voxels.
        x: i32,
        /// y coordinate in voxels.
        y: i32,
        /// z coordinate in voxels.
        z: i32,
    },
    /// A coordinate is not a multiple of the tensor stride it was declared with.
    #[error("{op}: coordinate {value} is not a multiple of the tensor stride {tensor_stride}")]
    MisalignedCoordinate {
        /// Operation that checked the alignment.
        op: &'static str,
        /// The offending coordinate value.
        value: i32,
        /// The declared tensor stride.
        tensor_stride: u32,
    },
    /// Tensor shapes, row counts or channel counts do not fit together.
    #[error("{op}: shape mismatch: {detail}")]
    ShapeMismatch {
        /// Operation that found the mismatch.
        op: &'static str,
        /// What was expected and what was found.
        detail: String,
    },
    /// A configuration value is outside what the operation supports.
    #[error("{op}: unsupported configuration: {detail}")]
    Unsupported {
        /// Operation that rejected the configuration.
        op: &'static str,
        /// Which value and why.
        detail: String,
    },
    /// A transposed convolution found no finer coordinate set to map onto.
    #[error(
        "{op}: no coordinate set at tensor stride {tensor_stride} is cached for this input; \
         a transposed convolution needs the encoder's finer coordinates"
    )]
    MissingCoordinates {
        /// Operation that looked the set up.
        op: &'static str,
        /// The tensor stride that was looked up.
        tensor_stride: u32,
    },
    /// An error raised by candle.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
