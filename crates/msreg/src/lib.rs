//! # msreg
//!
//! Point cloud registration as a library: two raw clouds in, the rigid transform between
//! them out, through prepare (voxel grids, normals) → describe (FPFH, or the learned
//! MS-SVConv descriptor) → match (mutual or k-nearest in descriptor space) → estimate
//! (RANSAC, TEASER, FGR, SC²-PCR) → refine (point-to-plane ICP).
//!
//! Three levels, each built on the one below:
//! - [`Registration`]: the one-call API, a builder over descriptor, estimator, refiner and
//!   voxel (below);
//! - [`Pipeline`]: the stages as methods over any adapters of the ports of
//!   `msreg-geometry` (`DescriptorExtractor`, `FeatureMatcher`, `RobustEstimator`,
//!   `Refiner`), so a caller plugs in an estimator of its own with
//!   [`Pipeline::with_estimator`] (`examples/custom_estimator.rs`);
//! - [`PipelineConfig`]: every parameter, derived from one base voxel — the single source of
//!   the defaults every command uses.
//!
//! ```
//! use msreg::Registration;
//! use msreg_geometry::synthetic::demo_pair;
//!
//! let pair = demo_pair(3)?;
//! let result = Registration::builder().voxel_m(0.05).build()?.register(&pair.src, &pair.tgt)?;
//! println!("valid: {}, T_tgt_from_src = {}", result.valid(), result.t_tgt_from_src());
//! # assert!(result.valid());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Errors are one enum, [`Error`], wrapping each stage's own.

mod auto_voxel;
mod config;
mod descriptor;
mod error;
pub mod estimator;
pub mod free_space;
pub mod pipeline;
mod registration;

pub use auto_voxel::{auto_base_voxel, auto_base_voxel_for_pair};
pub use config::{DescribeAt, NormalsTowards, PipelineConfig};
pub use descriptor::{AnyDescriptor, DescriptorChoice, DescriptorError, DescriptorKind};
pub use error::{Error, Result};
pub use estimator::{AnyEstimator, EstimatorKind};
pub use pipeline::{
    AnyMatcher, Candidate, ClassicalPipeline, ConfigurablePipeline, Estimated, Evaluation, Outcome,
    Pipeline, Prepared, StageTimings, classical, classical_with, downsample_with_normals, evaluate,
    learned_with, prepare, prepare_for, thin_for_matching,
};
pub use registration::{Registered, Registration, RegistrationBuilder};
