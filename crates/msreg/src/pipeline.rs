//! The registration pipeline: prepare → describe → match → estimate → refine, composed from
//! the ports of `msreg-geometry`. Each stage is a method, so that a caller with its own loop
//! (the evaluation engine, with its descriptor cache) runs the same recipe as
//! [`Pipeline::run`].

use std::borrow::Cow;
use std::time::Instant;

use msreg_geometry::fpfh::{Fpfh, FpfhConfig};
use msreg_geometry::matcher::{KnnConfig, KnnMatcher, MatcherConfig, MutualMatcher};
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::normals::{NormalConfig, estimate_normals};
use msreg_geometry::ports::{
    DescriptorExtractor, Estimate, FeatureMatcher, Refinement, Refiner, RobustEstimator,
};
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_geometry::visibility::FreeSpaceCount;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_geometry::{Correspondence, Descriptors, MatchedPoints, PointCloud};
use msreg_model::MsSvConvExtractor;
use msreg_robust::{Icp, Ransac};
use nalgebra::{Isometry3, Point3};

use crate::Result;
use crate::estimator::ransac_config;
use crate::free_space::{Evidence, FreeSpaceCheck, choose, first_max, matches_within};
use crate::{AnyDescriptor, AnyEstimator, DescribeAt, Error, NormalsTowards, PipelineConfig};

/// Correspondences kept by the k-nearest matcher ([`PipelineConfig::knn`]): what SC²-PCR's
/// paper solves per pair.
pub const KNN_MAX_CORRESPONDENCES: usize = 5000;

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
    /// Refinement (0 without it; with hypothesis verification the refinements are part of
    /// `estimate`, as the two interleave).
    pub refine: f64,
    /// Everything, load included.
    pub total: f64,
}

/// A cloud prepared for the pipeline: the coarse FPFH-level cloud and the base-level cloud
/// that refinement runs on, both with normals.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Voxelised at the FPFH voxel, with normals; `None` when prepared for a descriptor of
    /// the base grid ([`DescribeAt::BaseGrid`]), which nothing then reads it for.
    pub coarse: Option<PointCloud>,
    /// Voxelised at the base voxel, with normals.
    pub fine: PointCloud,
    /// Where the cloud's sensor was, in the cloud's frame, when known: verification then
    /// weighs how many points a hypothesis puts where this sensor saw through
    /// ([`crate::free_space`]). [`prepare`] puts it at the origin when
    /// [`PipelineConfig::sensors_at_origin`] says so.
    pub viewpoint: Option<Point3<f64>>,
}

impl Prepared {
    /// The cloud the descriptor sees and the matches live on.
    ///
    /// # Errors
    /// [`Error::Input`] for the FPFH grid of a cloud prepared without it.
    pub fn described(&self, describe_at: DescribeAt) -> Result<&PointCloud> {
        match describe_at {
            DescribeAt::FpfhGrid => self.coarse.as_ref().ok_or_else(|| {
                Error::Input(
                    "the cloud was prepared for a base-grid descriptor: it has no FPFH grid".into(),
                )
            }),
            DescribeAt::BaseGrid => Ok(&self.fine),
        }
    }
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

/// What stages 4 and 5 found ([`Pipeline::estimate_and_refine`]), with their times.
#[derive(Debug, Clone)]
pub struct Estimated {
    /// The chosen estimate.
    pub estimate: Estimate,
    /// Whether it counts as found (valid, at least [`PipelineConfig::min_inliers`] inliers).
    pub valid: bool,
    /// Its refinement, when the pipeline refines and the estimate counts as found.
    pub refinement: Option<Refinement>,
    /// Estimation, seconds (with verification, the hypotheses' refinements too).
    pub estimate_s: f64,
    /// Refinement, seconds (0 with verification: counted in `estimate_s`).
    pub refine_s: f64,
    /// With verification, every hypothesis that counted as found and its refinement, in the
    /// estimator's order; empty without verification or when none counted as found.
    pub candidates: Vec<Candidate>,
    /// The position of the chosen hypothesis in `candidates` (`None` when it is empty).
    pub chosen_candidate: Option<usize>,
}

impl Estimated {
    /// The final transform: refined when refinement ran.
    pub fn t_tgt_from_src(&self) -> Isometry3<f64> {
        self.refinement.as_ref().map_or(self.estimate.t_tgt_from_src, |r| r.t_tgt_from_src)
    }
}

/// One refined hypothesis of verification, with what it was judged by.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// The estimator's hypothesis.
    pub estimate: Estimate,
    /// Its refinement.
    pub refinement: Refinement,
    /// Putative matches within one base voxel under the refined transform.
    pub matches_within_voxel: usize,
    /// The base-grid points of either cloud the other's sensor saw, and of those the ones in
    /// its free space, under the refined transform; `None` when no viewpoint is known.
    pub free_space: Option<FreeSpaceCount>,
}

/// What verification chose, as [`Estimated`] reports it.
struct Verified {
    estimate: Estimate,
    /// The chosen hypothesis's refinement; `None` when none counted as found.
    refinement: Option<Refinement>,
    candidates: Vec<Candidate>,
    chosen: Option<usize>,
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
) -> Result<PointCloud> {
    let down = voxelize(cloud, voxel_m, VoxelMode::Mean)?.cloud;
    let tree = KdTree3::new(down.positions())?;
    let normal_config = NormalConfig {
        radius_m: normal_radius_m,
        max_neighbors: 30,
        orientation: towards.orientation(),
    };
    let normals = estimate_normals(&down, &tree, &normal_config)?;
    Ok(down.with_normals(normals)?)
}

/// Voxelises `cloud` at the FPFH and base voxels of `config`, with normals on both, for a
/// descriptor that reads the normals of the cloud it describes: [`prepare_for`] with `true`.
///
/// # Errors
/// If the cloud is empty, spans too many voxels, or the configuration is invalid.
pub fn prepare(cloud: &PointCloud, config: &PipelineConfig) -> Result<Prepared> {
    prepare_for(cloud, config, true)
}

/// Voxelises `cloud` at the FPFH and base voxels of `config`, with normals on both;
/// `described_normals` says whether the descriptor reads the normals of the cloud it
/// describes ([`DescriptorExtractor::reads_normals`]). Normals a descriptor reads are
/// oriented as [`PipelineConfig::normals_towards`] says; the others serve point-to-plane ICP
/// alone, which ignores their sign, so they skip [`NormalsTowards::Consistent`]'s spanning
/// tree and face the centroid instead (the other rules cost nothing and are kept).
///
/// # Errors
/// If the cloud is empty, spans too many voxels, or the configuration is invalid.
pub fn prepare_for(
    cloud: &PointCloud,
    config: &PipelineConfig,
    described_normals: bool,
) -> Result<Prepared> {
    config.check()?;
    let fpfh_voxel = config.fpfh_voxel_m();
    // A base-grid descriptor reads neither the FPFH grid nor its normals.
    let coarse = match config.describe_at {
        DescribeAt::FpfhGrid => Some(downsample_with_normals(
            cloud,
            fpfh_voxel,
            config.normal_radius_voxels * fpfh_voxel,
            config.normals_towards,
        )?),
        DescribeAt::BaseGrid => None,
    };
    let fine_read = config.describe_at == DescribeAt::BaseGrid && described_normals;
    let fine_towards = match config.normals_towards {
        NormalsTowards::Consistent if !fine_read => NormalsTowards::Centroid,
        towards => towards,
    };
    Ok(Prepared {
        coarse,
        fine: downsample_with_normals(
            cloud,
            config.base_voxel_m,
            2.0 * config.base_voxel_m,
            fine_towards,
        )?,
        viewpoint: config.sensors_at_origin.then(Point3::origin),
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
) -> Result<(PointCloud, Descriptors)> {
    if descriptors.len() != cloud.len() {
        return Err(Error::Input(format!(
            "{} descriptors for {} points",
            descriptors.len(),
            cloud.len()
        )));
    }
    let keep = voxelize(cloud, voxel_m, VoxelMode::Representative)?.representative;
    Ok((cloud.select(&keep)?, descriptors.select(&keep)?))
}

/// The matcher chosen by [`PipelineConfig::knn`]: the mutual test, or the `k` nearest
/// descriptors both ways with a confidence (low overlap).
#[derive(Debug, Clone)]
pub enum AnyMatcher {
    /// Mutual nearest neighbours.
    Mutual(MutualMatcher),
    /// The k nearest both ways, the most confident [`KNN_MAX_CORRESPONDENCES`] kept.
    Knn(KnnMatcher),
}

impl AnyMatcher {
    /// The matcher `config` asks for, on at most `max_match_points` random points per cloud.
    ///
    /// # Errors
    /// If `knn` is zero.
    pub fn new(config: &PipelineConfig) -> Result<Self> {
        Ok(match config.knn {
            None => Self::Mutual(MutualMatcher::new(MatcherConfig {
                max_points: config.max_match_points,
                mutual: true,
                seed: config.seed,
            })),
            Some(k) => Self::Knn(KnnMatcher::new(KnnConfig {
                max_points: config.max_match_points,
                k,
                max_correspondences: KNN_MAX_CORRESPONDENCES,
                seed: config.seed,
            })?),
        })
    }
}

impl FeatureMatcher for AnyMatcher {
    type Error = msreg_geometry::Error;

    fn match_features(
        &self,
        src: &Descriptors,
        tgt: &Descriptors,
    ) -> Result<Vec<Correspondence>, Self::Error> {
        match self {
            Self::Mutual(m) => m.match_features(src, tgt),
            Self::Knn(m) => m.match_features(src, tgt),
        }
    }
}

/// The stages of one pipeline, any adapters of the ports.
#[derive(Debug, Clone)]
pub struct Pipeline<D, M, E, R> {
    /// Computes descriptors on the described clouds.
    pub extractor: D,
    /// Matches them.
    pub matcher: M,
    /// Estimates the transform from the matches.
    pub estimator: E,
    /// Refines it on the fine clouds, if present.
    pub refiner: Option<R>,
}

/// The classical pipeline the learned descriptor must beat.
pub type ClassicalPipeline = Pipeline<Fpfh, AnyMatcher, Ransac, Icp>;

/// The pipeline with descriptor and estimator chosen at run time.
pub type ConfigurablePipeline = Pipeline<AnyDescriptor, AnyMatcher, AnyEstimator, Icp>;

/// FPFH with the parameters `config` derives (radius 5 FPFH voxels, 100 neighbours).
pub fn fpfh(config: &PipelineConfig) -> Fpfh {
    Fpfh::new(FpfhConfig {
        radius_m: config.feature_radius_voxels * config.fpfh_voxel_m(),
        max_neighbors: 100,
    })
}

/// FPFH + mutual matching (k-nearest with [`PipelineConfig::knn`]) + RANSAC (+ point-to-plane
/// ICP) configured from `config`.
///
/// # Errors
/// If a derived parameter is invalid (non-positive voxel).
pub fn classical(config: &PipelineConfig) -> Result<ClassicalPipeline> {
    config.check()?;
    Ok(Pipeline {
        extractor: fpfh(config),
        matcher: AnyMatcher::new(config)?,
        estimator: Ransac::new(ransac_config(config))?,
        refiner: refiner(config)?,
    })
}

/// The refiner `config` asks for: point-to-plane ICP ([`PipelineConfig::icp_config`]) when
/// `refine` is set.
///
/// # Errors
/// If the derived ICP distance is invalid.
pub fn refiner(config: &PipelineConfig) -> Result<Option<Icp>> {
    Ok(config.refine.then(|| Icp::new(config.icp_config())).transpose()?)
}

/// [`classical`] with `estimator` in place of its RANSAC.
///
/// # Errors
/// As [`classical`].
pub fn classical_with(
    config: &PipelineConfig,
    estimator: AnyEstimator,
) -> Result<ConfigurablePipeline> {
    configured(config, AnyDescriptor::Fpfh(fpfh(config)), estimator)
}

/// [`classical_with`] with the learned descriptor in place of FPFH, describing (and matching)
/// the clouds voxelised at the base grid, the model's finest grid.
///
/// # Errors
/// As [`classical`], and if `config` does not describe the base grid.
pub fn learned_with(
    config: &PipelineConfig,
    extractor: MsSvConvExtractor,
    model: std::path::PathBuf,
    estimator: AnyEstimator,
) -> Result<ConfigurablePipeline> {
    configured(config, AnyDescriptor::MsSvConv(Box::new(extractor), model), estimator)
}

/// The pipeline `config` describes with `descriptor` and `estimator` (built, for our own,
/// by [`AnyEstimator::new`] from the same `config`).
///
/// # Errors
/// As [`classical`], and if a learned descriptor meets a `config` that describes the FPFH
/// grid.
pub fn configured(
    config: &PipelineConfig,
    descriptor: AnyDescriptor,
    estimator: AnyEstimator,
) -> Result<ConfigurablePipeline> {
    if matches!(descriptor, AnyDescriptor::MsSvConv(..))
        && config.describe_at != DescribeAt::BaseGrid
    {
        return Err(Error::Config(
            "the learned descriptor describes the base-grid clouds (set describe_at = BaseGrid)"
                .into(),
        ));
    }
    Ok(classical(config)?.with_extractor(descriptor).with_estimator(estimator))
}

impl<D, M, E, R> Pipeline<D, M, E, R> {
    /// The same pipeline with `estimator` in place of its own: how a caller plugs in a
    /// [`RobustEstimator`] of its own.
    pub fn with_estimator<E2>(self, estimator: E2) -> Pipeline<D, M, E2, R> {
        Pipeline {
            extractor: self.extractor,
            matcher: self.matcher,
            estimator,
            refiner: self.refiner,
        }
    }

    /// The same pipeline with `extractor` in place of its descriptor.
    pub fn with_extractor<D2>(self, extractor: D2) -> Pipeline<D2, M, E, R> {
        Pipeline {
            extractor,
            matcher: self.matcher,
            estimator: self.estimator,
            refiner: self.refiner,
        }
    }
}

impl<D, M, E, R> Pipeline<D, M, E, R>
where
    D: DescriptorExtractor + Sync,
    M: FeatureMatcher,
    E: RobustEstimator,
    R: Refiner,
{
    /// Stage 1: voxelises `cloud` and estimates normals ([`prepare_for`]), orienting the
    /// described cloud's normals only when this pipeline's descriptor reads them.
    ///
    /// # Errors
    /// As [`prepare_for`].
    pub fn prepare(&self, cloud: &PointCloud, config: &PipelineConfig) -> Result<Prepared> {
        prepare_for(cloud, config, self.extractor.reads_normals())
    }

    /// Stage 2: describes the cloud of `prepared` that `config` says the descriptor sees.
    ///
    /// # Errors
    /// The extractor's, as [`Error::Stage`].
    pub fn describe(&self, prepared: &Prepared, config: &PipelineConfig) -> Result<Descriptors> {
        describe_with(&self.extractor, prepared, config)
    }

    /// Stage 3: matches two described clouds, each thinned first to one point per
    /// `match_voxel_factor` base voxels when the base grid is described.
    ///
    /// # Errors
    /// If a descriptor set does not fit its cloud, or the matcher fails.
    pub fn match_described(
        &self,
        src: (&Prepared, &Descriptors),
        tgt: (&Prepared, &Descriptors),
        config: &PipelineConfig,
    ) -> Result<MatchedPoints> {
        let (src_c, tgt_c) =
            (src.0.described(config.describe_at)?, tgt.0.described(config.describe_at)?);
        let thinned = match matching_voxel_m(config) {
            Some(voxel_m) => Some((
                thin_for_matching(src_c, src.1, voxel_m).map_err(|e| e.on("source"))?,
                thin_for_matching(tgt_c, tgt.1, voxel_m).map_err(|e| e.on("target"))?,
            )),
            None => None,
        };
        match &thinned {
            Some(((sc, sd), (tc, td))) => self.match_points((sc, sd), (tc, td)),
            None => self.match_points((src_c, src.1), (tgt_c, tgt.1)),
        }
    }

    /// Stages 2 and 3's hand-over in one: the points of `prepared` the matcher sees and their
    /// descriptors. With a base-grid descriptor and [`PipelineConfig::match_voxel_factor`],
    /// one point per matching voxel, described alone when the extractor can
    /// ([`DescriptorExtractor::describe_points`]) and otherwise selected from the whole
    /// cloud's descriptors — the same points and descriptors as [`Pipeline::describe`] then
    /// [`Pipeline::match_described`]'s thinning, without describing the points it drops.
    ///
    /// # Errors
    /// The extractor's, as [`Error::Stage`]; an empty cloud.
    pub fn describe_for_matching<'a>(
        &self,
        prepared: &'a Prepared,
        config: &PipelineConfig,
    ) -> Result<(Cow<'a, PointCloud>, Descriptors)> {
        describe_for_matching_with(&self.extractor, prepared, config)
    }

    /// Stage 3 on clouds the matcher sees whole: matches `src`'s descriptors to `tgt`'s and
    /// pairs up their points.
    ///
    /// # Errors
    /// If a descriptor set does not fit its cloud, or the matcher fails.
    pub fn match_points(
        &self,
        src: (&PointCloud, &Descriptors),
        tgt: (&PointCloud, &Descriptors),
    ) -> Result<MatchedPoints> {
        for (side, (cloud, descriptors)) in [("source", src), ("target", tgt)] {
            if descriptors.len() != cloud.len() {
                return Err(Error::Input(format!(
                    "{side}: {} descriptors for {} points",
                    descriptors.len(),
                    cloud.len()
                )));
            }
        }
        let correspondences =
            self.matcher.match_features(src.1, tgt.1).map_err(|e| Error::stage("match", e))?;
        Ok(MatchedPoints::from_correspondences(src.0, tgt.0, &correspondences)?)
    }

    /// Stage 4: the robust estimate, and whether it counts as found (valid with at least
    /// [`PipelineConfig::min_inliers`] inliers).
    ///
    /// # Errors
    /// The estimator's, as [`Error::Stage`] (too few matches, degenerate input); an estimator
    /// that finds no valid transform is not an error.
    pub fn estimate(
        &self,
        matches: &MatchedPoints,
        config: &PipelineConfig,
    ) -> Result<(Estimate, bool)> {
        let estimate = self.estimator.estimate(matches).map_err(|e| Error::stage("estimate", e))?;
        let valid = estimate.valid && estimate.inliers.len() >= config.min_inliers;
        Ok((estimate, valid))
    }

    /// Stages 4 and 5 with verification ([`PipelineConfig::verify_hypotheses`] = `k`): the
    /// estimator's best `k` hypotheses (at least one), each that counts as found refined on
    /// the base-grid clouds; when a cloud's [`Prepared::viewpoint`] is known, the one
    /// [`crate::free_space::FreeSpaceConfig::rule`] chooses by matches within a voxel and the
    /// sensors' free space, otherwise the one whose refinement has the highest fitness (the
    /// first on a tie); when none counts as found, the first, invalid. With `None`, stage 4
    /// then stage 5.
    ///
    /// # Errors
    /// The estimator's or refiner's, as [`Error::Stage`] (`estimate` or `refine`);
    /// [`Error::Config`] when verification is asked for without a refiner.
    pub fn estimate_and_refine(
        &self,
        matches: &MatchedPoints,
        src: &Prepared,
        tgt: &Prepared,
        config: &PipelineConfig,
    ) -> Result<Estimated> {
        let clock = Instant::now();
        if config.verify_hypotheses.is_none() {
            let (estimate, valid) = self.estimate(matches, config)?;
            let estimate_s = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let refinement =
                if valid { self.refine(src, tgt, &estimate.t_tgt_from_src)? } else { None };
            let refine_s = clock.elapsed().as_secs_f64();
            return Ok(Estimated {
                estimate,
                valid,
                refinement,
                estimate_s,
                refine_s,
                candidates: Vec::new(),
                chosen_candidate: None,
            });
        }
        let Verified { estimate, refinement, candidates, chosen } =
            self.verified(matches, src, tgt, config)?;
        let estimate_s = clock.elapsed().as_secs_f64();
        Ok(Estimated {
            estimate,
            valid: refinement.is_some(),
            refinement,
            estimate_s,
            refine_s: 0.0,
            candidates,
            chosen_candidate: chosen,
        })
    }

    /// Verification: see [`Pipeline::estimate_and_refine`].
    fn verified(
        &self,
        matches: &MatchedPoints,
        src: &Prepared,
        tgt: &Prepared,
        config: &PipelineConfig,
    ) -> Result<Verified> {
        let k = config.verify_hypotheses.unwrap_or(1);
        if self.refiner.is_none() {
            return Err(Error::Config(
                "verifying hypotheses needs the refiner (refine = true)".into(),
            ));
        }
        let mut hypotheses = self
            .estimator
            .hypotheses(matches, k.max(1))
            .map_err(|e| Error::stage("estimate", e))?;
        // An estimator that offers none is asked for its estimate: verification then is the
        // unverified path.
        if hypotheses.is_empty() {
            hypotheses
                .push(self.estimator.estimate(matches).map_err(|e| Error::stage("estimate", e))?);
        }
        let free_space = FreeSpaceCheck::new(src, tgt, config)?;
        let voxel_m = f64::from(config.base_voxel_m);
        let mut candidates = Vec::with_capacity(hypotheses.len());
        let mut fallback = None;
        for h in hypotheses {
            if !(h.valid && h.inliers.len() >= config.min_inliers) {
                fallback.get_or_insert(h);
                continue;
            }
            if let Some(r) = self.refine(src, tgt, &h.t_tgt_from_src)? {
                candidates.push(Candidate {
                    matches_within_voxel: matches_within(matches, &r.t_tgt_from_src, voxel_m),
                    free_space: free_space.as_ref().map(|f| f.count(src, tgt, &r.t_tgt_from_src)),
                    estimate: h,
                    refinement: r,
                });
            }
        }
        let best = match &free_space {
            Some(_) => {
                let evidence: Vec<Evidence> = candidates
                    .iter()
                    .map(|c| Evidence {
                        matches_within_voxel: c.matches_within_voxel,
                        free_space: c.free_space.unwrap_or_default(),
                    })
                    .collect();
                choose(&evidence, config.free_space.rule)
            }
            None => {
                first_max(candidates.iter().enumerate().map(|(i, c)| (i, c.refinement.fitness)))
            }
        };
        // No hypothesis counts as found: the estimator's first (its best guess, for
        // reporting), invalid.
        let (estimate, refinement) = match (best, fallback) {
            (Some(b), _) => {
                let chosen = &candidates[b];
                (chosen.estimate.clone(), Some(chosen.refinement.clone()))
            }
            (None, Some(estimate)) => (estimate, None),
            (None, None) => (self.estimate(matches, config)?.0, None),
        };
        Ok(Verified { estimate, refinement, candidates, chosen: best })
    }

    /// Stage 5: refines `t_tgt_from_src` on the base-grid clouds, when the pipeline has a
    /// refiner (`None` otherwise).
    ///
    /// # Errors
    /// The refiner's, as [`Error::Stage`].
    pub fn refine(
        &self,
        src: &Prepared,
        tgt: &Prepared,
        t_tgt_from_src: &Isometry3<f64>,
    ) -> Result<Option<Refinement>> {
        self.refiner
            .as_ref()
            .map(|r| r.refine(&src.fine, &tgt.fine, t_tgt_from_src))
            .transpose()
            .map_err(|e| Error::stage("refine", e))
    }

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
    ) -> Result<Outcome> {
        let mut timings = StageTimings::default();
        let clock = Instant::now();
        // `Pipeline::prepare` by hand: a closure over `self` would ask the matcher and the
        // estimator to be Sync as well.
        let described_normals = self.extractor.reads_normals();
        let (src_p, tgt_p) = rayon::join(
            || prepare_for(src, config, described_normals),
            || prepare_for(tgt, config, described_normals),
        );
        let (src_p, tgt_p) =
            (src_p.map_err(|e| e.on("source"))?, tgt_p.map_err(|e| e.on("target"))?);
        timings.preprocess = clock.elapsed().as_secs_f64();
        tracing::info!(
            src_points = src_p.described(config.describe_at)?.len(),
            tgt_points = tgt_p.described(config.describe_at)?.len(),
            described_voxel_m = match config.describe_at {
                DescribeAt::FpfhGrid => config.fpfh_voxel_m(),
                DescribeAt::BaseGrid => config.base_voxel_m,
            },
            "preprocessed"
        );

        let clock = Instant::now();
        // Only the extractor crosses threads: a caller's matcher or estimator need not be Sync.
        let extractor = &self.extractor;
        let (src_d, tgt_d) = rayon::join(
            || describe_for_matching_with(extractor, &src_p, config),
            || describe_for_matching_with(extractor, &tgt_p, config),
        );
        let (src_d, tgt_d) =
            (src_d.map_err(|e| e.on("source"))?, tgt_d.map_err(|e| e.on("target"))?);
        timings.describe = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let matches = self.match_points((&src_d.0, &src_d.1), (&tgt_d.0, &tgt_d.1))?;
        timings.match_ = clock.elapsed().as_secs_f64();
        tracing::info!(correspondences = matches.len(), "matched");

        let found = self.estimate_and_refine(&matches, &src_p, &tgt_p, config)?;
        timings.estimate = found.estimate_s;
        timings.refine = found.refine_s;
        tracing::info!(inliers = found.estimate.inliers.len(), valid = found.valid, "estimated");
        let t_tgt_from_src = found.t_tgt_from_src();
        let Estimated { estimate, valid, refinement, .. } = found;
        Ok(Outcome { t_tgt_from_src, valid, matches, estimate, refinement, timings })
    }
}

/// The matching voxel of a base-grid descriptor with [`PipelineConfig::match_voxel_factor`]:
/// the matcher sees one described point per voxel of this side; `None` when it sees the
/// described cloud whole.
fn matching_voxel_m(config: &PipelineConfig) -> Option<f32> {
    match (config.describe_at, config.match_voxel_factor) {
        (DescribeAt::BaseGrid, Some(factor)) => Some(factor * config.base_voxel_m),
        _ => None,
    }
}

/// [`Pipeline::describe_for_matching`] with `extractor`.
fn describe_for_matching_with<'a, D: DescriptorExtractor>(
    extractor: &D,
    prepared: &'a Prepared,
    config: &PipelineConfig,
) -> Result<(Cow<'a, PointCloud>, Descriptors)> {
    let cloud = prepared.described(config.describe_at)?;
    let Some(voxel_m) = matching_voxel_m(config) else {
        return Ok((Cow::Borrowed(cloud), describe_with(extractor, prepared, config)?));
    };
    // The points thin_for_matching keeps, so that both routes match the same points.
    let keep = voxelize(cloud, voxel_m, VoxelMode::Representative)?.representative;
    let descriptors = match extractor.describe_points(cloud, &keep) {
        Some(described) => described.map_err(|e| Error::stage("describe", e))?,
        None => describe_with(extractor, prepared, config)?.select(&keep)?,
    };
    Ok((Cow::Owned(cloud.select(&keep)?), descriptors))
}

fn describe_with<D: DescriptorExtractor>(
    extractor: &D,
    prepared: &Prepared,
    config: &PipelineConfig,
) -> Result<Descriptors> {
    extractor
        .describe(prepared.described(config.describe_at)?)
        .map_err(|e| Error::stage("describe", e))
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

#[cfg(test)]
mod tests {
    use msreg_geometry::synthetic::demo_pair;

    use super::*;

    /// A per-point descriptor (the point's coordinates and its distance from the origin),
    /// which may or may not describe a subset alone.
    struct Coordinates {
        subsets: bool,
    }

    impl DescriptorExtractor for Coordinates {
        type Error = msreg_geometry::Error;

        fn name(&self) -> &str {
            "coordinates"
        }

        fn describe(&self, cloud: &PointCloud) -> std::result::Result<Descriptors, Self::Error> {
            let rows = cloud.positions().iter().flat_map(|p| [p.x, p.y, p.z, p.coords.norm()]);
            Descriptors::new(4, rows.collect())
        }

        fn describe_points(
            &self,
            cloud: &PointCloud,
            at: &[u32],
        ) -> Option<std::result::Result<Descriptors, Self::Error>> {
            self.subsets.then(|| self.describe(cloud)?.select(at))
        }
    }

    /// [`Coordinates`] declaring that it reads positions only.
    struct PositionsOnly;

    impl DescriptorExtractor for PositionsOnly {
        type Error = msreg_geometry::Error;

        fn name(&self) -> &str {
            "positions-only"
        }

        fn describe(&self, cloud: &PointCloud) -> std::result::Result<Descriptors, Self::Error> {
            Coordinates { subsets: false }.describe(cloud)
        }

        fn reads_normals(&self) -> bool {
            false
        }
    }

    /// Whether every normal of `cloud` faces its centroid.
    fn faces_centroid(cloud: &PointCloud) -> bool {
        let c = cloud.centroid().unwrap().cast::<f32>();
        cloud.positions().iter().zip(cloud.normals().unwrap()).all(|(p, n)| n.dot(&(c - p)) >= 0.0)
    }

    #[test]
    fn only_normals_a_descriptor_reads_are_oriented_over_the_surface() {
        let pair = demo_pair(2).unwrap();
        let base = PipelineConfig::for_base_voxel(0.05, 0);
        assert_eq!(base.normals_towards, NormalsTowards::Consistent);
        let at_base = PipelineConfig { describe_at: DescribeAt::BaseGrid, ..base.clone() };
        let consistent = prepare(&pair.src, &at_base).unwrap().fine;
        // The fixture has normals that consistent orientation turns away from the centroid,
        // so facing the centroid tells the two rules apart.
        assert!(!faces_centroid(&consistent));
        let with = |extractor_reads: bool, config: &PipelineConfig| {
            prepare_for(&pair.src, config, extractor_reads).unwrap()
        };
        assert_eq!(with(true, &at_base).fine, consistent);
        let unread = with(false, &at_base).fine;
        assert!(faces_centroid(&unread));
        // The same points and, up to sign, the same normals.
        assert_eq!(unread.positions(), consistent.positions());
        for (a, b) in unread.normals().unwrap().iter().zip(consistent.normals().unwrap()) {
            assert!((a.dot(b).abs() - 1.0).abs() < 1e-5);
        }
        // The pipeline asks its descriptor.
        let pipeline = classical(&at_base).unwrap();
        let reads = pipeline.with_extractor(Coordinates { subsets: false });
        assert_eq!(reads.prepare(&pair.src, &at_base).unwrap().fine, consistent);
        let ignores = classical(&at_base).unwrap().with_extractor(PositionsOnly);
        assert!(faces_centroid(&ignores.prepare(&pair.src, &at_base).unwrap().fine));
        // At the FPFH grid the described cloud is the coarse one: the base grid's normals
        // serve ICP alone.
        let prepared = with(true, &base);
        assert!(faces_centroid(&prepared.fine));
        assert!(!faces_centroid(prepared.coarse.as_ref().unwrap()));
    }

    #[test]
    fn described_for_matching_equals_described_then_thinned_either_way() {
        let pair = demo_pair(2).unwrap();
        let config = PipelineConfig {
            describe_at: DescribeAt::BaseGrid,
            match_voxel_factor: Some(2.0),
            refine: false,
            ..PipelineConfig::for_base_voxel(0.05, 0)
        };
        let (src_p, tgt_p) =
            (prepare(&pair.src, &config).unwrap(), prepare(&pair.tgt, &config).unwrap());
        // A base-grid descriptor reads no FPFH grid, so none is made.
        assert!(src_p.coarse.is_none());
        assert!(src_p.described(DescribeAt::FpfhGrid).is_err());
        for subsets in [false, true] {
            let pipeline = classical(&config).unwrap().with_extractor(Coordinates { subsets });
            let (src_d, tgt_d) = (
                pipeline.describe(&src_p, &config).unwrap(),
                pipeline.describe(&tgt_p, &config).unwrap(),
            );
            assert_eq!(src_d.len(), src_p.fine.len());
            let thinned = thin_for_matching(&src_p.fine, &src_d, 0.1).unwrap();
            let (points, descriptors) = pipeline.describe_for_matching(&src_p, &config).unwrap();
            assert!(
                points.len() < src_p.fine.len() / 2,
                "{} of {}",
                points.len(),
                src_p.fine.len()
            );
            assert_eq!(*points, thinned.0);
            assert_eq!(descriptors, thinned.1);
            let staged =
                pipeline.match_described((&src_p, &src_d), (&tgt_p, &tgt_d), &config).unwrap();
            let (tgt_points, tgt_descriptors) =
                pipeline.describe_for_matching(&tgt_p, &config).unwrap();
            let direct = pipeline
                .match_points((&points, &descriptors), (&tgt_points, &tgt_descriptors))
                .unwrap();
            assert_eq!(staged.src(), direct.src());
            assert_eq!(staged.tgt(), direct.tgt());
            // A descriptor set that does not fit its cloud is an error, not a panic.
            let one = descriptors.select(&[0]).unwrap();
            assert!(
                pipeline.match_points((&points, &one), (&tgt_points, &tgt_descriptors)).is_err()
            );
        }
    }
}
