//! The ports: the traits every stage of the registration pipeline implements.
//!
//! ## Design
//! The ports live in the bottom crate next to the domain types they speak in, so that an
//! adapter (FPFH here, the learned descriptor in `msreg-model`, the estimators in
//! `msreg-robust`) depends on this crate only and never on another adapter. The ports do no IO.
//!
//! Each trait has an associated `Error` so that an adapter keeps its own error type; the
//! composition root (`xtask`) erases them. Hot paths take adapters as generics; a stage chosen
//! at run time goes behind `Box<dyn …>`.

use nalgebra::Isometry3;

use crate::cloud::PointCloud;
use crate::correspondence::{Correspondence, MatchedPoints};
use crate::descriptors::Descriptors;

/// The error bound every port's associated error type satisfies.
pub trait PortError: std::error::Error + Send + Sync + 'static {}
impl<E: std::error::Error + Send + Sync + 'static> PortError for E {}

/// Computes one descriptor per point of a cloud (FPFH, MS-SVConv, …).
pub trait DescriptorExtractor {
    /// What can go wrong.
    type Error: PortError;

    /// A short name for reports and the CLI (`"fpfh"`, `"msvconv"`).
    fn name(&self) -> &str;

    /// One descriptor per point of `cloud`, row `i` for point `i`.
    ///
    /// # Errors
    /// When the cloud is unusable for this descriptor (too few points, missing normals that
    /// cannot be estimated).
    fn describe(&self, cloud: &PointCloud) -> Result<Descriptors, Self::Error>;

    /// The descriptors of the points `at` of `cloud` (indices; row `k` for point `at[k]`),
    /// computed without describing the others, when this extractor can: each row is then
    /// what [`DescriptorExtractor::describe`] gives that point (up to rounding). `None` (the
    /// default) when it describes whole clouds only, as a network whose descriptor of a
    /// point depends on all the others; the caller then describes the cloud and selects.
    /// Callers that describe many points and match few (the learned pipeline matches one
    /// point per FPFH voxel of its base grid) save the rest.
    ///
    /// # Errors
    /// As [`DescriptorExtractor::describe`], and for an index past the cloud.
    fn describe_points(
        &self,
        cloud: &PointCloud,
        at: &[u32],
    ) -> Option<Result<Descriptors, Self::Error>> {
        let _ = (cloud, at);
        None
    }

    /// Whether [`DescriptorExtractor::describe`] reads the normals of the cloud it is given.
    /// A pipeline orients the normals of a cloud it describes (a spanning tree over the
    /// cloud, so that their signs do not depend on the frame) only when this says so; normals
    /// it keeps for point-to-plane ICP alone need no orientation, as ICP ignores their sign.
    /// `true` (the default) unless the extractor reads positions only.
    fn reads_normals(&self) -> bool {
        true
    }
}

/// Matches source descriptors to target descriptors.
pub trait FeatureMatcher {
    /// What can go wrong.
    type Error: PortError;

    /// Putative correspondences; indices refer to the rows of `src` and `tgt`.
    ///
    /// # Errors
    /// When the descriptors are empty or of different dimensions.
    fn match_features(
        &self,
        src: &Descriptors,
        tgt: &Descriptors,
    ) -> Result<Vec<Correspondence>, Self::Error>;
}

/// The inliers one stage of an estimator kept (TEASER reports several stages, RANSAC one).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageInliers {
    /// The stage (`"ransac"`, `"max_clique"`, `"rotation"`, `"translation"`).
    pub stage: &'static str,
    /// Indices into the [`MatchedPoints`] the estimator was given, ascending.
    pub inliers: Vec<u32>,
}

/// What a [`RobustEstimator`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The transform mapping source points into the target frame.
    pub t_tgt_from_src: Isometry3<f64>,
    /// Indices into the matches that agree with the transform, ascending.
    pub inliers: Vec<u32>,
    /// Whether the estimator stands behind the transform. An invalid estimate still carries
    /// its best guess, for reporting.
    pub valid: bool,
    /// Inliers per stage, in pipeline order; the last stage's set equals `inliers`.
    pub stages: Vec<StageInliers>,
}

/// Estimates a rigid transform from putative correspondences that contain outliers.
pub trait RobustEstimator {
    /// What can go wrong.
    type Error: PortError;

    /// A short name for reports and the CLI (`"ransac"`, `"teaser"`).
    fn name(&self) -> &str;

    /// Estimates `t_tgt_from_src` from `matches`; deterministic for a fixed configuration
    /// (seeds are part of the configuration).
    ///
    /// # Errors
    /// Degenerate input (fewer matches than the minimal sample) is an error; failing to find a
    /// consistent transform is not: it returns an [`Estimate`] with `valid == false`.
    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate, Self::Error>;

    /// Up to `max` candidate estimates, best first by the estimator's own score, for a
    /// caller that verifies them on the dense clouds (low overlap, where the best-scoring
    /// consensus on the matches is often wrong and a lesser one right). At least one when
    /// `Ok` and `max ≥ 1`; the first is [`RobustEstimator::estimate`]'s. The default
    /// offers only that one.
    ///
    /// # Errors
    /// As [`RobustEstimator::estimate`].
    fn hypotheses(
        &self,
        matches: &MatchedPoints,
        max: usize,
    ) -> Result<Vec<Estimate>, Self::Error> {
        let _ = max;
        Ok(vec![self.estimate(matches)?])
    }
}

/// What a [`Refiner`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// The refined transform.
    pub t_tgt_from_src: Isometry3<f64>,
    /// Whether the convergence criteria were met before the iteration limit.
    pub converged: bool,
    /// Iterations run.
    pub iterations: usize,
    /// Fraction of source points with a target neighbour within the correspondence distance.
    pub fitness: f64,
    /// RMS distance of those inlier pairs, metres.
    pub inlier_rmse_m: f64,
}

/// Refines a coarse transform on the dense clouds (ICP and its variants).
pub trait Refiner {
    /// What can go wrong.
    type Error: PortError;

    /// Refines `t_tgt_from_src_init`.
    ///
    /// # Errors
    /// When the clouds are empty or lack the attributes the method needs (point-to-plane needs
    /// target normals).
    fn refine(
        &self,
        src: &PointCloud,
        tgt: &PointCloud,
        t_tgt_from_src_init: &Isometry3<f64>,
    ) -> Result<Refinement, Self::Error>;
}

/// One training example: two overlapping clouds and their known positive correspondences.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingPair {
    /// The source cloud.
    pub src: PointCloud,
    /// The target cloud.
    pub tgt: PointCloud,
    /// Pairs of points that are the same physical point.
    pub positives: Vec<Correspondence>,
    /// The relative pose, when the source knows it (supervised pairs); UDGE pairs are built
    /// with exactly known correspondences instead.
    pub t_tgt_from_src: Option<Isometry3<f64>>,
}

/// A source of training pairs (supervised pairs with poses, UDGE pairs from single scans,
/// synthetic shapes). Filled by `msreg-udge`.
pub trait PairSource: Send + Sync {
    /// What can go wrong.
    type Error: PortError;

    /// Number of distinct base examples (an epoch's length).
    fn len(&self) -> usize;

    /// Whether the source has no example.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pair `index` (`< len()`), randomised by `seed`: the same `(index, seed)` gives the same
    /// pair, so training is reproducible and can resume.
    ///
    /// # Errors
    /// When the underlying data cannot be read or yields no usable pair.
    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair, Self::Error>;
}
