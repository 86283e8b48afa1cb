//! The registration pipeline: preprocess → describe → match → estimate → refine, composed from
//! the ports of `msreg-geometry`.

mod auto_voxel;
mod config;
mod descriptor;

use std::time::Instant;

use anyhow::Context as _;
use msreg_geometry::fpfh::{Fpfh, FpfhConfig};
use msreg_geometry::matcher::{MatcherConfig, MutualMatcher};
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::normals::{NormalConfig, NormalOrientation, estimate_normals};
use msreg_geometry::ports::{
    DescriptorExtractor, Estimate, FeatureMatcher, Refinement, Refiner, RobustEstimator,
};
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_geometry::{Descriptors, MatchedPoints, PointCloud};
use msreg_model::MsSvConvExtractor;
use msreg_robust::{Fgr, Icp, IcpConfig, Ransac, RansacConfig, Sc2, Teaser};
use nalgebra::{Isometry3, Point3};

pub use auto_voxel::auto_base_voxel;
pub use config::{DescribeAt, NormalsTowards, PipelineConfig};
pub use descriptor::{AnyDescriptor, DescriptorChoice, DescriptorError};

/// Wall time of each stage, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    /// Reading the files (filled by the caller that loads them).
    pub load: f64,
    /// Voxel downsampling and normals.
    pub preprocess: f64,
    /// Descriptors.
    pub describe: f64,
    /// Descriptor matching.
    #[serde(rename = "match")]
    pub match_: f64,
    /// Robust estimation.
    pub estimate: f64,
    /// Refinement (0 without it).
    pub refine: f64,
    /// Everything, load included.
    pub total: f64,
}

/// A cloud prepared for the pipeline: the coarse FPFH-level cloud and the base-level cloud
/// that refinement runs on, both with normals.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Voxelised at the FPFH voxel, with normals.
    pub coarse: PointCloud,
    /// Voxelised at the base voxel, with normals.
    pub fine: PointCloud,
}

/// Everything one registration produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The final transform (refined when refinement ran).
    pub t_tgt_from_src: Isometry3<f64>,
    /// Whether the estimator found a valid transform with at least
    /// [`PipelineConfig::min_inliers`] inliers.
    pub valid: bool,
    /// The putative correspondences, as points of the described clouds.
    pub matches: MatchedPoints,
    /// The estimator's result.
    pub estimate: Estimate,
    /// The refiner's result, when it ran.
    pub refinement: Option<Refinement>,
    /// Stage times (load left at 0).
    pub timings: StageTimings,
}

/// Errors of a registration against the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Rotation error, degrees.
    pub rre_deg: f64,
    /// Translation error, metres.
    pub rte_m: f64,
    /// Fraction of the putative correspondences within the inlier distance under the ground
    /// truth (the quantity behind feature-match recall).
    pub inlier_ratio: f64,
}

/// Voxelises `cloud` at `voxel_m` (mean mode) and estimates normals within `normal_radius_m`
/// (30 neighbours at most, oriented as `towards` says).
///
/// # Errors
/// If the cloud is empty, spans too many voxels, or a parameter is not positive.
pub fn downsample_with_normals(
    cloud: &PointCloud,
    voxel_m: f32,
    normal_radius_m: f32,
    towards: NormalsTowards,
) -> anyhow::Result<PointCloud> {
    let down = voxelize(cloud, voxel_m, VoxelMode::Mean)?.cloud;
    let tree = KdTree3::new(down.positions())?;
    let normal_config = NormalConfig {
        radius_m: normal_radius_m,
        max_neighbors: 30,
        orientation: match towards {
            NormalsTowards::Origin => NormalOrientation::TowardsViewpoint(Point3::origin()),
            NormalsTowards::Centroid => NormalOrientation::TowardsCentroid,
            // 10 neighbours: a connected graph on a voxelised surface, cheap to span.
            NormalsTowards::Consistent => NormalOrientation::Consistent { neighbors: 10 },
        },
    };
    let normals = estimate_normals(&down, &tree, &normal_config)?;
    Ok(down.with_normals(normals)?)
}

/// Voxelises `cloud` at the FPFH and base voxels of `config`, with normals on both.
///
/// # Errors
/// If the cloud is empty, spans too many voxels, or the configuration is invalid.
pub fn prepare(cloud: &PointCloud, config: &PipelineConfig) -> anyhow::Result<Prepared> {
    let fpfh_voxel = config.fpfh_voxel_m();
    Ok(Prepared {
        coarse: downsample_with_normals(
            cloud,
            fpfh_voxel,
            config.normal_radius_voxels * fpfh_voxel,
            config.normals_towards,
        )?,
        fine: downsample_with_normals(
            cloud,
            config.base_voxel_m,
            2.0 * config.base_voxel_m,
            config.normals_towards,
        )?,
    })
}

/// One point of `cloud` per occupied voxel of side `voxel_m` (the first in the cloud's
/// order), with its descriptor: what the matcher sees of a cloud described at a finer grid.
///
/// # Errors
/// If `cloud` is empty, the voxel is not positive, or `descriptors` has another length.
pub fn thin_for_matching(
    cloud: &PointCloud,
    descriptors: &Descriptors,
    voxel_m: f32,
) -> anyhow::Result<(PointCloud, Descriptors)> {
    anyhow::ensure!(
        descriptors.len() == cloud.len(),
        "{} descriptors for {} points",
        descriptors.len(),
        cloud.len()
    );
    let keep = voxelize(cloud, voxel_m, VoxelMode::Representative)?.representative;
    Ok((cloud.select(&keep)?, descriptors.select(&keep)?))
}

/// The stages of one pipeline, any adapters of the ports.
#[derive(Debug, Clone)]
pub struct Pipeline<D, M, E, R> {
    /// Computes descriptors on the coarse clouds.
    pub extractor: D,
    /// Matches them.
    pub matcher: M,
    /// Estimates the transform from the matches.
    pub estimator: E,
    /// Refines it on the fine clouds, if present.
    pub refiner: Option<R>,
}

/// The classical pipeline the learned descriptor must beat.
pub type ClassicalPipeline = Pipeline<Fpfh, MutualMatcher, Ransac, Icp>;

/// FPFH + mutual matching + RANSAC (+ point-to-plane ICP) configured from `config`.
///
/// # Errors
/// If a derived parameter is invalid (non-positive voxel).
pub fn classical(config: &PipelineConfig) -> anyhow::Result<ClassicalPipeline> {
    anyhow::ensure!(
        config.base_voxel_m.is_finite() && config.base_voxel_m > 0.0,
        "the base voxel must be a positive length, got {}",
        config.base_voxel_m
    );
    let fpfh_voxel = config.fpfh_voxel_m();
    let distance_m = f64::from(config.ransac_distance_voxels * fpfh_voxel);
    let ransac = RansacConfig {
        edge_length_ratio: Some(0.9),
        distance_check_m: Some(distance_m),
        max_iterations: config.ransac_max_iterations,
        confidence: config.ransac_confidence,
        seed: config.seed,
        ..RansacConfig::open3d(distance_m)
    };
    let icp =
        IcpConfig::point_to_plane(f64::from(config.icp_distance_voxels * config.base_voxel_m));
    Ok(Pipeline {
        extractor: Fpfh::new(FpfhConfig {
            radius_m: config.feature_radius_voxels * fpfh_voxel,
            max_neighbors: 100,
        }),
        matcher: MutualMatcher::new(MatcherConfig {
            max_points: config.max_match_points,
            mutual: true,
            seed: config.seed,
        }),
        estimator: Ransac::new(ransac)?,
        refiner: config.refine.then(|| Icp::new(icp)).transpose()?,
    })
}

/// A robust estimator chosen at run time (the CLI's `--estimator`). All of them report
/// `msreg_robust::Error`, so one enum dispatches without boxing.
#[derive(Debug, Clone)]
pub enum AnyEstimator {
    /// Feature-matching RANSAC.
    Ransac(Ransac),
    /// TEASER (max clique, GNC-TLS rotation, adaptive-voting translation).
    Teaser(Teaser),
    /// Fast Global Registration.
    Fgr(Fgr),
    /// SC²-PCR (second-order spatial compatibility), for low overlap.
    Sc2(Sc2),
}

impl RobustEstimator for AnyEstimator {
    type Error = msreg_robust::Error;

    fn name(&self) -> &str {
        match self {
            Self::Ransac(e) => e.name(),
            Self::Teaser(e) => e.name(),
            Self::Fgr(e) => e.name(),
            Self::Sc2(e) => e.name(),
        }
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate, Self::Error> {
        match self {
            Self::Ransac(e) => e.estimate(matches),
            Self::Teaser(e) => e.estimate(matches),
            Self::Fgr(e) => e.estimate(matches),
            Self::Sc2(e) => e.estimate(matches),
        }
    }
}

/// The pipeline with descriptor and estimator chosen at run time.
pub type ConfigurablePipeline = Pipeline<AnyDescriptor, MutualMatcher, AnyEstimator, Icp>;

/// [`classical`] with `estimator` in place of its RANSAC.
///
/// # Errors
/// As [`classical`].
pub fn classical_with(
    config: &PipelineConfig,
    estimator: AnyEstimator,
) -> anyhow::Result<ConfigurablePipeline> {
    let Pipeline { extractor, matcher, refiner, .. } = classical(config)?;
    Ok(Pipeline { extractor: AnyDescriptor::Fpfh(extractor), matcher, estimator, refiner })
}

/// [`classical_with`] with the learned descriptor in place of FPFH, describing (and matching)
/// the clouds voxelised at the base grid, the model's finest grid.
///
/// # Errors
/// As [`classical`].
pub fn learned_with(
    config: &PipelineConfig,
    extractor: MsSvConvExtractor,
    model: std::path::PathBuf,
    estimator: AnyEstimator,
) -> anyhow::Result<ConfigurablePipeline> {
    anyhow::ensure!(
        config.describe_at == DescribeAt::BaseGrid,
        "the learned descriptor describes the base-grid clouds (set describe_at = BaseGrid)"
    );
    let Pipeline { matcher, refiner, .. } = classical(config)?;
    Ok(Pipeline {
        extractor: AnyDescriptor::MsSvConv(Box::new(extractor), model),
        matcher,
        estimator,
        refiner,
    })
}

/// The RANSAC of [`classical`], for callers that choose the estimator.
///
/// # Errors
/// As [`classical`].
pub fn classical_ransac(config: &PipelineConfig) -> anyhow::Result<Ransac> {
    Ok(classical(config)?.estimator)
}

impl<D, M, E, R> Pipeline<D, M, E, R>
where
    D: DescriptorExtractor + Sync,
    M: FeatureMatcher,
    E: RobustEstimator,
    R: Refiner,
{
    /// Registers `src` to `tgt` (both raw clouds), preprocessing them with `config`.
    ///
    /// # Errors
    /// On bad input (empty clouds, too few matches for the estimator) or a stage's failure;
    /// an estimator that finds no valid transform is not an error (`Outcome::valid`).
    pub fn run(
        &self,
        src: &PointCloud,
        tgt: &PointCloud,
        config: &PipelineConfig,
    ) -> anyhow::Result<Outcome> {
        let mut timings = StageTimings::default();
        let clock = Instant::now();
        let (src_p, tgt_p) = rayon::join(|| prepare(src, config), || prepare(tgt, config));
        let (src_p, tgt_p) = (src_p.context("source")?, tgt_p.context("target")?);
        timings.preprocess = clock.elapsed().as_secs_f64();
        tracing::info!(
            src_points = src_p.coarse.len(),
            tgt_points = tgt_p.coarse.len(),
            fpfh_voxel_m = config.fpfh_voxel_m(),
            "preprocessed"
        );

        let (src_c, tgt_c) = match config.describe_at {
            DescribeAt::FpfhGrid => (&src_p.coarse, &tgt_p.coarse),
            DescribeAt::BaseGrid => (&src_p.fine, &tgt_p.fine),
        };
        let clock = Instant::now();
        let extractor = &self.extractor;
        let (src_d, tgt_d) =
            rayon::join(|| extractor.describe(src_c), || extractor.describe(tgt_c));
        let (src_d, tgt_d) =
            (src_d.context("source descriptors")?, tgt_d.context("target descriptors")?);
        timings.describe = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let thinned = match (config.describe_at, config.match_voxel_factor) {
            (DescribeAt::BaseGrid, Some(factor)) => {
                let voxel_m = factor * config.base_voxel_m;
                Some((
                    thin_for_matching(src_c, &src_d, voxel_m)?,
                    thin_for_matching(tgt_c, &tgt_d, voxel_m)?,
                ))
            }
            _ => None,
        };
        let ((src_c, src_d), (tgt_c, tgt_d)) = match &thinned {
            Some(((sc, sd), (tc, td))) => ((sc, sd), (tc, td)),
            None => ((src_c, &src_d), (tgt_c, &tgt_d)),
        };
        let correspondences = self.matcher.match_features(src_d, tgt_d)?;
        let matches = MatchedPoints::from_correspondences(src_c, tgt_c, &correspondences)?;
        timings.match_ = clock.elapsed().as_secs_f64();
        tracing::info!(correspondences = matches.len(), "matched");

        let clock = Instant::now();
        let estimate = self.estimator.estimate(&matches)?;
        timings.estimate = clock.elapsed().as_secs_f64();
        let valid = estimate.valid && estimate.inliers.len() >= config.min_inliers;
        tracing::info!(inliers = estimate.inliers.len(), valid, "estimated");

        let clock = Instant::now();
        let refinement = match (&self.refiner, valid) {
            (Some(refiner), true) => {
                Some(refiner.refine(&src_p.fine, &tgt_p.fine, &estimate.t_tgt_from_src)?)
            }
            _ => None,
        };
        timings.refine = clock.elapsed().as_secs_f64();
        let t_tgt_from_src =
            refinement.as_ref().map_or(estimate.t_tgt_from_src, |r| r.t_tgt_from_src);
        Ok(Outcome { t_tgt_from_src, valid, matches, estimate, refinement, timings })
    }
}

/// Compares `outcome` with the ground truth `t_tgt_from_src_gt`.
pub fn evaluate(
    outcome: &Outcome,
    t_tgt_from_src_gt: &Isometry3<f64>,
    inlier_distance_m: f64,
) -> Evaluation {
    let good = outcome
        .matches
        .src()
        .iter()
        .zip(outcome.matches.tgt())
        .filter(|(s, t)| (t_tgt_from_src_gt * *s - *t).norm() < inlier_distance_m)
        .count();
    Evaluation {
        rre_deg: rotation_error_deg(&outcome.t_tgt_from_src, t_tgt_from_src_gt),
        rte_m: translation_error_m(&outcome.t_tgt_from_src, t_tgt_from_src_gt),
        inlier_ratio: if outcome.matches.is_empty() {
            0.0
        } else {
            good as f64 / outcome.matches.len() as f64
        },
    }
}
