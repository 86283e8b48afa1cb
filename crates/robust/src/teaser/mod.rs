//! TEASER: certifiably robust registration by decoupling scale, rotation and translation
//! (Yang, Shi, Carlone 2020), implemented from SPEC §5, i.e. from TEASER++'s
//! `registration.cc`, without its code.
//!
//! ## Pipeline
//! 1. [`scale`]: the scale is known (1) or estimated by scalar TLS over the length ratios of
//!    all pairwise measurements;
//! 2. [`graph`]: the pairwise-consistency graph, edge `(i, j)` iff
//!    `| ‖dst_j − dst_i‖ − s·‖src_j − src_i‖ | ≤ 2·β₀·√cbar2`;
//! 3. [`max_clique`]: its maximum clique (exact branch and bound or greedy): the
//!    correspondences that are all pairwise consistent;
//! 4. [`invariants`] + [`rotation`]: GNC-TLS rotation over the clique's chain (or complete)
//!    translation-invariant measurements, target side divided by the scale, noise bound
//!    `2·β₀/s`;
//! 5. [`translation`]: component-wise scalar TLS over `dst_k − s·R·src_k` on the clique;
//! 6. with [`TeaserConfig::polish`] (not a TEASER++ step; off in the presets, on in the
//!    registration pipeline) and a known scale: the least-squares motion of the
//!    translation inliers, refitted on those it maps within `β₀` until that set settles.
//!    The voted translation is only as fine as the noise bound allows (4.6° and 9.8 cm
//!    from the ICP result on redkitchen 1 → 0 with the learned matches, 0.8° and 0.9 cm
//!    polished), and ICP from the polished motion converges in fewer iterations.
//!
//! The [`Estimate`] lists the inliers of the three stages, as correspondence indices:
//! `"max_clique"` (the clique), `"rotation"` (the clique members that are an endpoint of at
//! least one measurement GNC-TLS kept; the measurements themselves are in
//! [`TeaserOutcome::rotation_inlier_pairs`]) and `"translation"` (the clique members within
//! `β₀·√cbar2` of the translation on every axis). Its final inliers are the translation
//! stage's.
//!
//! ## Validity
//! TEASER++ declares every solution with a clique of two or more members valid. This
//! implementation also requires what a rigid transform needs, so that degenerate input
//! yields `valid == false` instead of an arbitrary rotation: at least 3 correspondences,
//! a clique of at least 2, at least 3 translation inliers, and rotation-inlier measurements
//! that are not all parallel (second singular value of `Σ s_k d_kᵀ` above
//! [`RANK_TOLERANCE`] of the first). Fewer than 3
//! correspondences is an invalid result, not an error (the contract for TEASER).

pub mod config;
pub mod graph;
pub mod invariants;
pub mod max_clique;
pub mod rotation;
pub mod scale;
pub mod tls;
pub mod translation;

use std::time::{Duration, Instant};

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

pub use self::config::{MaxCliqueMode, RotationTimGraph, ScaleMode, TeaserConfig};
use self::graph::ConsistencyGraph;
use self::rotation::{GncTlsParams, gnc_tls_rotation};
use crate::error::{Error, Result};
use crate::kabsch::{RANK_TOLERANCE, fit_unchecked};

/// Fewest correspondences TEASER attempts: a rigid transform needs three points.
pub const MIN_CORRESPONDENCES: usize = 3;

/// Wall-clock time of each stage of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimings {
    /// Scale estimation (zero with a known scale).
    pub scale: Duration,
    /// Building the consistency graph.
    pub graph: Duration,
    /// The maximum clique search (cores, greedy bound, branch and bound).
    pub max_clique: Duration,
    /// GNC-TLS rotation, measurements included.
    pub rotation: Duration,
    /// Translation TLS.
    pub translation: Duration,
    /// The least-squares refit ([`TeaserConfig::polish`]; zero without it).
    pub polish: Duration,
    /// The whole run, input checks included.
    pub total: Duration,
}

/// What a TEASER run found, with what [`Estimate`] has no room for.
#[derive(Debug, Clone, PartialEq)]
pub struct TeaserOutcome {
    /// The estimate, as [`RobustEstimator::estimate`] returns it. Its transform holds the
    /// rotation and translation of `dst ≈ s·R·src + t`; it maps source into target exactly
    /// only when [`TeaserOutcome::scale`] is 1.
    pub estimate: Estimate,
    /// The scale `s` (1 in [`ScaleMode::Known`]).
    pub scale: f64,
    /// Edges of the consistency graph.
    pub graph_edges: usize,
    /// Whether the clique is proven maximum.
    pub clique_proven_maximum: bool,
    /// Whether the clique search stopped at [`TeaserConfig::max_clique_time_limit_s`].
    pub clique_timed_out: bool,
    /// The rotation measurements `(root, leaf)` (correspondence indices) GNC-TLS kept.
    pub rotation_inlier_pairs: Vec<(u32, u32)>,
    /// GNC-TLS iterations run.
    pub rotation_iterations: usize,
    /// Why the estimate is invalid, `None` when it is valid.
    pub invalid_reason: Option<&'static str>,
    /// Time per stage.
    pub timings: StageTimings,
}

/// The TEASER estimator, implementing [`RobustEstimator`] under the name `"teaser"`. See
/// the [module documentation](self) for the pipeline and the validity rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Teaser {
    config: TeaserConfig,
}

impl Teaser {
    /// A TEASER estimator with a validated configuration.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`TeaserConfig::validate`] reports it.
    pub fn new(config: TeaserConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &TeaserConfig {
        &self.config
    }

    /// Runs the pipeline on `matches`. Deterministic for a given input on any number of
    /// threads, unless the clique search hits its time limit.
    ///
    /// # Errors
    /// None today from the input (finite coordinates and `u32` indices are `MatchedPoints`'
    /// invariants; too few or degenerate correspondences give an invalid estimate); the
    /// `Result` is for a stage that fails.
    pub fn run(&self, matches: &MatchedPoints) -> Result<TeaserOutcome> {
        let mut outcome = Partial::new(Instant::now());
        if matches.len() < MIN_CORRESPONDENCES {
            return Ok(outcome.invalid("fewer than 3 correspondences"));
        }
        let (src, dst) = (matches.src(), matches.tgt());
        let Some(scale) = self.scale_stage(src, dst, &mut outcome) else {
            return Ok(outcome.invalid("no positive scale: source points coincide"));
        };
        let clique = self.clique_stage(src, dst, scale, &mut outcome);
        if clique.len() <= 1 {
            return Ok(outcome.invalid("max clique of size ≤ 1"));
        }
        let sigma = self.rotation_stage(src, dst, scale, &clique, &mut outcome);
        if !self.translation_stage(src, dst, scale, &clique, &mut outcome) {
            return Ok(outcome.invalid("no translation measurement"));
        }
        // `<=` also catches NaN singular values: `partial_cmp` is not `Greater` then.
        if sigma[1].partial_cmp(&(RANK_TOLERANCE * sigma[0])) != Some(std::cmp::Ordering::Greater) {
            return Ok(outcome.invalid(
                "rotation undetermined: the rotation inliers are collinear or coincident",
            ));
        }
        if outcome.translation_inliers.len() < MIN_CORRESPONDENCES {
            return Ok(outcome.invalid("fewer than 3 translation inliers"));
        }
        if self.config.polish && self.config.scale == ScaleMode::Known {
            polish(src, dst, self.config.noise_bound_m, &mut outcome);
        }
        Ok(outcome.finish(None))
    }

    /// Stage 0: the scale, 1 when known, else TLS over the length ratios (`None` when no
    /// positive scale exists: the source points coincide).
    fn scale_stage(
        &self,
        src: &[Point3<f64>],
        dst: &[Point3<f64>],
        outcome: &mut Partial,
    ) -> Option<f64> {
        let stage = Instant::now();
        let scale = match self.config.scale {
            ScaleMode::Known => 1.0,
            ScaleMode::Estimate => {
                let tolerance_m = 2.0 * self.config.inlier_range_m();
                let estimate = scale::estimate_scale(src, dst, tolerance_m)?;
                (estimate.scale.is_finite() && estimate.scale > 0.0).then_some(estimate.scale)?
            }
        };
        outcome.scale = scale;
        outcome.timings.scale = stage.elapsed();
        Some(scale)
    }

    /// Stages 1–2: the pairwise-consistency graph and its maximum clique (ascending indices).
    fn clique_stage(
        &self,
        src: &[Point3<f64>],
        dst: &[Point3<f64>],
        scale: f64,
        outcome: &mut Partial,
    ) -> Vec<u32> {
        let config = &self.config;
        let stage = Instant::now();
        let graph = ConsistencyGraph::build(src, dst, scale, 2.0 * config.inlier_range_m());
        outcome.graph_edges = graph.edge_count();
        outcome.timings.graph = stage.elapsed();

        let stage = Instant::now();
        let time_limit = Duration::try_from_secs_f64(config.max_clique_time_limit_s).ok();
        let found = max_clique::max_clique(&graph, config.max_clique, time_limit);
        drop(graph);
        outcome.timings.max_clique = stage.elapsed();
        outcome.clique_proven_maximum = found.proven_maximum;
        outcome.clique_timed_out = found.timed_out;
        outcome.clique.clone_from(&found.clique);
        found.clique
    }

    /// Stage 3: GNC-TLS rotation from the clique's translation-invariant measurements; the
    /// singular values of the inliers' cross-covariance, whose ratio says whether they fix a
    /// rotation at all.
    fn rotation_stage(
        &self,
        src: &[Point3<f64>],
        dst: &[Point3<f64>],
        scale: f64,
        clique: &[u32],
        outcome: &mut Partial,
    ) -> Vector3<f64> {
        let config = &self.config;
        let stage = Instant::now();
        let pairs = match config.rotation_tim_graph {
            RotationTimGraph::Chain => invariants::chain_pairs(clique),
            RotationTimGraph::Complete => invariants::complete_pairs(clique),
        };
        let src_tims = invariants::tims(src, &pairs);
        let dst_tims: Vec<Vector3<f64>> =
            invariants::tims(dst, &pairs).into_iter().map(|d| d / scale).collect();
        let rotation = gnc_tls_rotation(
            &src_tims,
            &dst_tims,
            &GncTlsParams {
                noise_bound_m: config.noise_bound_m * 2.0 / scale,
                gnc_factor: config.rotation_gnc_factor,
                max_iterations: config.rotation_max_iterations,
                cost_threshold_m2: config.rotation_cost_threshold_m2,
            },
        );
        outcome.rotation_iterations = rotation.iterations;
        outcome.rotation_inlier_pairs = pairs
            .iter()
            .zip(&rotation.inliers)
            .filter_map(|(&pair, &inlier)| inlier.then_some(pair))
            .collect();
        let mut rotation_inliers: Vec<u32> =
            outcome.rotation_inlier_pairs.iter().flat_map(|&(a, b)| [a, b]).collect();
        rotation_inliers.sort_unstable();
        rotation_inliers.dedup();
        outcome.rotation_inliers = rotation_inliers;
        outcome.rotation = rotation.rotation;
        outcome.timings.rotation = stage.elapsed();
        rotation.inlier_singular_values
    }

    /// Stage 4: adaptive-voting TLS translation over the clique's residuals under the
    /// rotation; `false` when there is no measurement.
    fn translation_stage(
        &self,
        src: &[Point3<f64>],
        dst: &[Point3<f64>],
        scale: f64,
        clique: &[u32],
        outcome: &mut Partial,
    ) -> bool {
        let stage = Instant::now();
        let r = outcome.rotation;
        let residuals: Vec<Vector3<f64>> = clique
            .iter()
            .map(|&k| dst[k as usize].coords - scale * (r * src[k as usize].coords))
            .collect();
        let Some(translation) =
            translation::tls_translation(&residuals, self.config.inlier_range_m())
        else {
            return false;
        };
        outcome.translation = translation.translation;
        outcome.translation_inliers = clique
            .iter()
            .zip(&translation.inliers)
            .filter_map(|(&k, &inlier)| inlier.then_some(k))
            .collect();
        outcome.timings.translation = stage.elapsed();
        true
    }
}

impl RobustEstimator for Teaser {
    type Error = Error;

    fn name(&self) -> &str {
        "teaser"
    }

    /// [`Teaser::run`] without the bookkeeping.
    ///
    /// # Errors
    /// As [`Teaser::run`].
    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate> {
        self.run(matches).map(|outcome| outcome.estimate)
    }
}

/// [`TeaserConfig::polish`]: the least-squares motion of the translation inliers in place of
/// the voted one, refitted on those of them it maps within the noise bound until that set
/// settles; the inlier sets stay.
fn polish(src: &[Point3<f64>], dst: &[Point3<f64>], noise_bound_m: f64, outcome: &mut Partial) {
    let stage = Instant::now();
    let mut kept = outcome.translation_inliers.clone();
    for _ in 0..POLISH_ROUNDS {
        let (p, q): (Vec<_>, Vec<_>) =
            kept.iter().map(|&k| (src[k as usize], dst[k as usize])).unzip();
        // The rotation stage checked that the inliers are not collinear; a fit that still
        // fails leaves the motion as it is.
        let Ok(fit) = fit_unchecked("teaser polish", &p, &q, None) else { break };
        outcome.rotation = fit.rotation.to_rotation_matrix();
        outcome.translation = fit.translation.vector;
        let within: Vec<u32> = outcome
            .translation_inliers
            .iter()
            .copied()
            .filter(|&k| (fit * src[k as usize] - dst[k as usize]).norm() <= noise_bound_m)
            .collect();
        if within == kept || within.len() < MIN_CORRESPONDENCES {
            break;
        }
        kept = within;
    }
    outcome.timings.polish = stage.elapsed();
}

/// Most refits of [`polish`].
const POLISH_ROUNDS: usize = 5;

/// The outcome under construction: every stage fills its part, and an early exit turns
/// what exists into an invalid [`TeaserOutcome`].
struct Partial {
    started: Instant,
    scale: f64,
    graph_edges: usize,
    clique: Vec<u32>,
    clique_proven_maximum: bool,
    clique_timed_out: bool,
    rotation: Rotation3<f64>,
    rotation_inlier_pairs: Vec<(u32, u32)>,
    rotation_inliers: Vec<u32>,
    rotation_iterations: usize,
    translation: Vector3<f64>,
    translation_inliers: Vec<u32>,
    timings: StageTimings,
}

impl Partial {
    fn new(started: Instant) -> Self {
        Self {
            started,
            scale: 1.0,
            graph_edges: 0,
            clique: Vec::new(),
            clique_proven_maximum: false,
            clique_timed_out: false,
            rotation: Rotation3::identity(),
            rotation_inlier_pairs: Vec::new(),
            rotation_inliers: Vec::new(),
            rotation_iterations: 0,
            translation: Vector3::zeros(),
            translation_inliers: Vec::new(),
            timings: StageTimings::default(),
        }
    }

    fn invalid(self, reason: &'static str) -> TeaserOutcome {
        tracing::debug!(reason, "teaser: invalid estimate");
        self.finish(Some(reason))
    }

    fn finish(mut self, invalid_reason: Option<&'static str>) -> TeaserOutcome {
        self.timings.total = self.started.elapsed();
        tracing::debug!(timings = ?self.timings, clique = self.clique.len(), "teaser finished");
        let rotation = UnitQuaternion::from_rotation_matrix(&self.rotation);
        let stages = vec![
            StageInliers { stage: "max_clique", inliers: self.clique },
            StageInliers { stage: "rotation", inliers: self.rotation_inliers },
            StageInliers { stage: "translation", inliers: self.translation_inliers.clone() },
        ];
        TeaserOutcome {
            estimate: Estimate {
                t_tgt_from_src: Isometry3::from_parts(
                    Translation3::from(self.translation),
                    rotation,
                ),
                inliers: self.translation_inliers,
                valid: invalid_reason.is_none(),
                stages,
            },
            scale: self.scale,
            graph_edges: self.graph_edges,
            clique_proven_maximum: self.clique_proven_maximum,
            clique_timed_out: self.clique_timed_out,
            rotation_inlier_pairs: self.rotation_inlier_pairs,
            rotation_iterations: self.rotation_iterations,
            invalid_reason,
            timings: self.timings,
        }
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
    use nalgebra::Point3;

    use super::*;
    use crate::testkit::{SyntheticMatchesConfig, synthetic_matches};

    fn teaser(noise_bound_m: f64) -> Teaser {
        Teaser::new(TeaserConfig {
            noise_bound_m,
            max_clique_time_limit_s: 30.0,
            ..TeaserConfig::paper_3dmatch()
        })
        .unwrap()
    }

    #[test]
    fn recovers_the_motion_and_reports_every_stage() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(500, 0.9, 1)).unwrap();
        let outcome = teaser(0.05).run(&problem.matches).unwrap();
        let est = &outcome.estimate;
        assert!(est.valid, "{:?}", outcome.invalid_reason);
        assert!(rotation_error_deg(&est.t_tgt_from_src, &problem.t_tgt_from_src) < 1.0);
        assert!(translation_error_m(&est.t_tgt_from_src, &problem.t_tgt_from_src) < 0.02);
        let names: Vec<&str> = est.stages.iter().map(|s| s.stage).collect();
        assert_eq!(names, ["max_clique", "rotation", "translation"]);
        assert_eq!(est.stages[2].inliers, est.inliers);
        // The clique is the 50 true inliers (σ = 1 cm against a 10 cm pairwise bound).
        assert_eq!(est.stages[0].inliers, problem.inliers);
        assert!(outcome.clique_proven_maximum && !outcome.clique_timed_out);
        assert!(est.inliers.len() >= 45);
        assert!((outcome.scale - 1.0).abs() < f64::EPSILON);
    }

    #[test]
    fn the_polish_is_the_least_squares_motion_of_the_same_inliers() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(500, 0.9, 1)).unwrap();
        let voted = teaser(0.05).run(&problem.matches).unwrap().estimate;
        let config = TeaserConfig { polish: true, ..config_of(0.05) };
        let polished = Teaser::new(config).unwrap().run(&problem.matches).unwrap().estimate;
        assert!(voted.valid && polished.valid);
        assert_eq!(polished.inliers, voted.inliers);
        assert_eq!(polished.stages, voted.stages);
        let (src, tgt) = (problem.matches.src(), problem.matches.tgt());
        let (p, q): (Vec<_>, Vec<_>) =
            voted.inliers.iter().map(|&k| (src[k as usize], tgt[k as usize])).unzip();
        let fit = crate::kabsch::kabsch(&p, &q).unwrap();
        assert!(rotation_error_deg(&polished.t_tgt_from_src, &fit) < 1e-9);
        assert!(translation_error_m(&polished.t_tgt_from_src, &fit) < 1e-12);
        let sse = |t: &Isometry3<f64>| {
            p.iter().zip(&q).map(|(a, b)| (t * a - b).norm_squared()).sum::<f64>()
        };
        assert!(
            sse(&polished.t_tgt_from_src) < sse(&voted.t_tgt_from_src),
            "{} against {}",
            sse(&polished.t_tgt_from_src),
            sse(&voted.t_tgt_from_src)
        );
        // With an estimated scale the voted motion stays: a rigid fit would ignore the scale.
        let config = TeaserConfig { polish: true, scale: ScaleMode::Estimate, ..config_of(0.05) };
        let scaled = Teaser::new(config).unwrap().run(&problem.matches).unwrap();
        let unpolished = TeaserConfig { scale: ScaleMode::Estimate, ..config_of(0.05) };
        let reference = Teaser::new(unpolished).unwrap().run(&problem.matches).unwrap();
        assert_eq!(scaled.estimate.t_tgt_from_src, reference.estimate.t_tgt_from_src);
    }

    fn config_of(noise_bound_m: f64) -> TeaserConfig {
        teaser(noise_bound_m).config().clone()
    }

    #[test]
    fn estimates_a_scale() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(300, 0.5, 2)).unwrap();
        let scaled = MatchedPoints::new(
            problem.matches.src().to_vec(),
            problem.matches.tgt().iter().map(|p| Point3::from(p.coords * 1.7)).collect(),
        )
        .unwrap();
        let config = TeaserConfig {
            noise_bound_m: 0.05,
            scale: ScaleMode::Estimate,
            ..TeaserConfig::paper_3dmatch()
        };
        let outcome = Teaser::new(config).unwrap().run(&scaled).unwrap();
        assert!(outcome.estimate.valid);
        assert!((outcome.scale - 1.7).abs() < 0.01, "{}", outcome.scale);
        let truth = problem.t_tgt_from_src;
        assert!(rotation_error_deg(&outcome.estimate.t_tgt_from_src, &truth) < 1.0);
    }

    #[test]
    fn tiny_and_degenerate_inputs_are_invalid() {
        let t = teaser(0.05);
        let p = |x: f64| Point3::new(x, 2.0 * x, -x);
        for m in [
            MatchedPoints::default(),
            MatchedPoints::new(vec![p(0.0), p(1.0)], vec![p(0.0), p(1.0)]).unwrap(),
        ] {
            let outcome = t.run(&m).unwrap();
            assert!(!outcome.estimate.valid);
            assert_eq!(outcome.estimate.stages.len(), 3);
        }
        let line: Vec<_> = (0..50).map(|i| p(0.1 * i as f64)).collect();
        let collinear = MatchedPoints::new(line.clone(), line).unwrap();
        let duplicates = MatchedPoints::new(vec![p(1.0); 50], vec![p(2.0); 50]).unwrap();
        for m in [collinear, duplicates] {
            let outcome = t.run(&m).unwrap();
            assert!(!outcome.estimate.valid, "{:?}", outcome.invalid_reason);
        }
        let mut bad = vec![p(0.0), p(1.0), Point3::new(0.0, 1.0, 0.0)];
        let good = bad.clone();
        bad[0].z = f64::NAN;
        // Non-finite input never reaches an estimator: `MatchedPoints` refuses it.
        assert!(MatchedPoints::new(bad, good).is_err());
    }
}
