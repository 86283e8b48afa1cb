//! The facade's error: each stage's crate keeps its own enum, wrapped here so that a caller
//! matches on one type and still reaches the cause (`source()`).

/// What can go wrong in a registration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting is out of its domain (a non-positive voxel, a learned descriptor asked to
    /// describe the FPFH grid, …).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The input clouds cannot be registered as given (empty, all points coincident, a
    /// single point to choose a voxel from).
    #[error("invalid input: {0}")]
    Input(String),
    /// Bad input clouds or a geometric stage's failure (empty cloud, non-finite point,
    /// too many voxels, descriptor and cloud lengths that differ).
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
    /// A robust estimator or the refiner rejected its input.
    #[error(transparent)]
    Robust(#[from] msreg_robust::Error),
    /// The learned descriptor could not be loaded or run.
    #[error(transparent)]
    Model(#[from] msreg_model::Error),
    /// An adapter behind a port failed (any descriptor, matcher, estimator or refiner,
    /// ours or a caller's own), with the stage it ran in.
    #[error("{stage}: {source}")]
    Stage {
        /// `describe`, `match`, `estimate` or `refine`, and the cloud where there are two.
        stage: &'static str,
        /// The adapter's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A stage failed on one of the two clouds.
    #[error("{cloud} cloud: {source}")]
    Cloud {
        /// `source` or `target`.
        cloud: &'static str,
        /// What failed.
        source: Box<Error>,
    },
}

impl Error {
    /// Wraps an adapter's error as the failure of `stage`.
    pub fn stage(
        stage: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self::Stage { stage, source: Box::new(source) }
    }

    /// Marks `self` as the failure on one cloud (`source` or `target`).
    pub(crate) fn on(self, cloud: &'static str) -> Self {
        Self::Cloud { cloud, source: Box::new(self) }
    }
}

/// The facade's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Fails with [`Error::Config`] unless `value_m` is a finite positive length.
pub(crate) fn check_positive_length(name: &str, value_m: f32) -> Result<()> {
    if value_m.is_finite() && value_m > 0.0 {
        Ok(())
    } else {
        Err(Error::Config(format!("{name} must be a positive length in metres, got {value_m}")))
    }
}
