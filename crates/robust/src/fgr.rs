//! Fast Global Registration as the reference evaluation runs it (SPEC §4.3, TP3D's
//! `fast_global_registration`): iteratively reweighted least squares with Geman–McClure
//! weights on the given correspondences, no feature matching and no graduated
//! non-convexity beyond a fixed μ schedule.
//!
//! ## Algorithm
//! Start from the identity with every weight 1 and μ = [`FgrConfig::mu_init_m2`]. At
//! iteration `i` (0-based), halve μ when `i > 0` and `i` is a multiple of
//! [`FgrConfig::mu_halving_interval`]; solve the linearised 6-DoF least squares for
//! `(ω, t)` — each correspondence contributes the three rows `w·[−[x']×, I]` and right-hand
//! side `w·(y − x')`, so the normal equations weigh it by `w²` — by `(AᵀA)⁻¹Aᵀb`; turn the
//! increment into a rigid motion with Rodrigues' formula (angle `‖ω‖`), compose it on the
//! left and move the points; then set `w = μ / (μ + ‖y − x'‖²)`.
//!
//! With μ starting at 1 m² the kernel is wide: FGR here is a local, outlier-tolerant
//! refinement from the identity, not a global method; the conformance suite records which
//! outlier ratios it survives.

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::error::{Error, Result};
use crate::kabsch::RANK_TOLERANCE;

/// Fewest correspondences FGR accepts, and fewest final inliers of a valid estimate.
pub const MIN_CORRESPONDENCES: usize = 3;

/// Configuration of [`Fgr`]. Build one from a preset:
/// `FgrConfig { inlier_distance_m: 0.05, ..FgrConfig::tp3d() }`.
#[derive(Debug, Clone, PartialEq)]
pub struct FgrConfig {
    /// Initial Geman–McClure scale μ, m² (the squared residual at which a weight is ½).
    /// Positive and finite.
    pub mu_init_m2: f64,
    /// Iterations, at least 1.
    pub iterations: usize,
    /// μ is halved at every positive multiple of this iteration index; at least 1.
    pub mu_halving_interval: usize,
    /// A correspondence is a final inlier when `‖T s − t‖ < inlier_distance_m`, metres
    /// (only for [`Estimate::inliers`] and validity; it does not influence the transform).
    /// Positive and finite.
    pub inlier_distance_m: f64,
}

impl FgrConfig {
    /// TP3D's call (SPEC §4.3): μ = 1 m² halved at iterations 5, 10 and 15, 20 iterations;
    /// inliers within 0.1 m, the evaluation's τ1 (SPEC §4.1).
    pub fn tp3d() -> Self {
        Self { mu_init_m2: 1.0, iterations: 20, mu_halving_interval: 5, inlier_distance_m: 0.1 }
    }

    /// Checks every field against the range its documentation states.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let invalid = |name: &'static str, value: String, reason: &'static str| {
            Err(Error::InvalidConfig { name, value, reason })
        };
        if !(self.mu_init_m2.is_finite() && self.mu_init_m2 > 0.0) {
            return invalid(
                "FgrConfig::mu_init_m2",
                self.mu_init_m2.to_string(),
                "must be positive and finite",
            );
        }
        if self.iterations == 0 {
            return invalid("FgrConfig::iterations", "0".into(), "must be at least 1");
        }
        if self.mu_halving_interval == 0 {
            return invalid("FgrConfig::mu_halving_interval", "0".into(), "must be at least 1");
        }
        if !(self.inlier_distance_m.is_finite() && self.inlier_distance_m > 0.0) {
            return invalid(
                "FgrConfig::inlier_distance_m",
                self.inlier_distance_m.to_string(),
                "must be positive and finite",
            );
        }
        Ok(())
    }
}

/// What an FGR run found.
#[derive(Debug, Clone, PartialEq)]
pub struct FgrOutcome {
    /// The estimate, as [`RobustEstimator::estimate`] returns it (one stage, `"fgr"`).
    pub estimate: Estimate,
    /// Iterations completed (fewer than configured when a system was singular).
    pub iterations: usize,
    /// μ at the last iteration, m².
    pub final_mu_m2: f64,
    /// Why the estimate is invalid, `None` when it is valid.
    pub invalid_reason: Option<&'static str>,
}

/// Fast Global Registration, implementing [`RobustEstimator`] under the name `"fgr"`. See the
/// [module documentation](self) for the algorithm.
#[derive(Debug, Clone, PartialEq)]
pub struct Fgr {
    config: FgrConfig,
}

impl Fgr {
    /// An FGR estimator with a validated configuration.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`FgrConfig::validate`] reports it.
    pub fn new(config: FgrConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &FgrConfig {
        &self.config
    }

    /// Runs FGR on `matches`. [`Estimate::valid`] is true iff every linear system was
    /// solvable and the final inliers (residual below [`FgrConfig::inlier_distance_m`]) are
    /// at least [`MIN_CORRESPONDENCES`] and not collinear.
    ///
    /// # Errors
    /// [`Error::TooFewCorrespondences`] for fewer than 3 matches (finite coordinates and
    /// `u32` indices are `MatchedPoints`' own invariants).
    pub fn run(&self, matches: &MatchedPoints) -> Result<FgrOutcome> {
        const OP: &str = "Fgr::estimate";
        crate::error::check_matches(OP, matches, MIN_CORRESPONDENCES)?;
        let n = matches.len();
        let (src, tgt) = (matches.src(), matches.tgt());
        let config = &self.config;
        let mut moved: Vec<Point3<f64>> = src.to_vec();
        let mut weights = vec![1.0; n];
        let mut total = Isometry3::identity();
        let mut mu = config.mu_init_m2;
        let mut iterations = 0;
        let mut invalid_reason = None;
        for i in 0..config.iterations {
            if i > 0 && i % config.mu_halving_interval == 0 {
                mu /= 2.0;
            }
            let Some(step) = solve_step(&moved, tgt, &weights) else {
                invalid_reason = Some("singular normal equations (degenerate correspondences)");
                break;
            };
            for p in &mut moved {
                *p = step * *p;
            }
            total = step * total;
            for ((w, p), q) in weights.iter_mut().zip(&moved).zip(tgt) {
                *w = mu / (mu + (q - p).norm_squared());
            }
            iterations = i + 1;
        }
        let limit_sq = config.inlier_distance_m * config.inlier_distance_m;
        let inliers: Vec<u32> = (0..n)
            .filter(|&k| (tgt[k] - total * src[k]).norm_squared() < limit_sq)
            .map(|k| k as u32)
            .collect();
        if invalid_reason.is_none() {
            if inliers.len() < MIN_CORRESPONDENCES {
                invalid_reason = Some("fewer than 3 inliers");
            } else if !spans_plane(inliers.iter().map(|&k| src[k as usize])) {
                invalid_reason = Some("the inliers are collinear or coincident");
            }
        }
        tracing::debug!(iterations, inliers = inliers.len(), ?invalid_reason, "fgr finished");
        Ok(FgrOutcome {
            estimate: Estimate {
                t_tgt_from_src: total,
                valid: invalid_reason.is_none(),
                stages: vec![StageInliers { stage: "fgr", inliers: inliers.clone() }],
                inliers,
            },
            iterations,
            final_mu_m2: mu,
            invalid_reason,
        })
    }
}

impl RobustEstimator for Fgr {
    type Error = Error;

    fn name(&self) -> &str {
        "fgr"
    }

    /// [`Fgr::run`] without the bookkeeping.
    ///
    /// # Errors
    /// As [`Fgr::run`].
    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate> {
        self.run(matches).map(|outcome| outcome.estimate)
    }
}

/// One Gauss–Newton step: the rigid increment from the row-weighted linearised system, or
/// `None` when the normal equations are not positive definite.
fn solve_step(
    moved: &[Point3<f64>],
    tgt: &[Point3<f64>],
    weights: &[f64],
) -> Option<Isometry3<f64>> {
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    for ((p, q), &w) in moved.iter().zip(tgt).zip(weights) {
        let w2 = w * w;
        let r = q - p;
        // Rows of J = [−[p]×, I]: row a is (e_a × p)ᵀ… written out for the three axes.
        let rows = [
            Vector6::new(0.0, p.z, -p.y, 1.0, 0.0, 0.0),
            Vector6::new(-p.z, 0.0, p.x, 0.0, 1.0, 0.0),
            Vector6::new(p.y, -p.x, 0.0, 0.0, 0.0, 1.0),
        ];
        for (row, residual) in rows.iter().zip(r.iter()) {
            ata += (row * w2) * row.transpose();
            atb += row * (w2 * residual);
        }
    }
    // Cholesky fails on an exactly singular system; a numerically singular one (collinear
    // points) yields a spin about the line, which the collinearity check of the final
    // inliers rejects.
    let x = ata.cholesky()?.solve(&atb);
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let omega = Vector3::new(x[0], x[1], x[2]);
    let t = Vector3::new(x[3], x[4], x[5]);
    Some(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(omega)))
}

/// Whether `points` span at least a plane: the second eigenvalue of their centred scatter
/// exceeds [`RANK_TOLERANCE`] times the first.
fn spans_plane(points: impl Iterator<Item = Point3<f64>> + Clone) -> bool {
    let (mut count, mut sum) = (0usize, Vector3::zeros());
    for p in points.clone() {
        count += 1;
        sum += p.coords;
    }
    if count < 3 {
        return false;
    }
    let mean = sum / count as f64;
    let mut scatter = nalgebra::Matrix3::zeros();
    for p in points {
        let d = p.coords - mean;
        scatter += d * d.transpose();
    }
    let mut eigen: Vec<f64> = scatter.symmetric_eigenvalues().iter().copied().collect();
    eigen.sort_by(|a, b| b.total_cmp(a));
    eigen[1] > RANK_TOLERANCE * eigen[0]
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};

    use super::*;
    use crate::testkit::{SyntheticMatchesConfig, synthetic_matches};

    #[test]
    fn converges_on_clean_matches() {
        let problem = synthetic_matches(&SyntheticMatchesConfig {
            noise_sigma_m: 0.0,
            ..SyntheticMatchesConfig::cube(300, 0.0, 3)
        })
        .unwrap();
        let outcome = Fgr::new(FgrConfig::tp3d()).unwrap().run(&problem.matches).unwrap();
        assert!(outcome.estimate.valid, "{:?}", outcome.invalid_reason);
        assert_eq!(outcome.iterations, 20);
        assert!((outcome.final_mu_m2 - 0.125).abs() < 1e-15);
        let est = &outcome.estimate.t_tgt_from_src;
        assert!(rotation_error_deg(est, &problem.t_tgt_from_src) < 1e-6);
        assert!(translation_error_m(est, &problem.t_tgt_from_src) < 1e-6);
        assert_eq!(outcome.estimate.inliers.len(), 300);
    }

    #[test]
    fn degenerate_inputs() {
        let fgr = Fgr::new(FgrConfig::tp3d()).unwrap();
        let p = |x: f64| Point3::new(x, 2.0 * x, -x);
        let two = MatchedPoints::new(vec![p(0.0), p(1.0)], vec![p(0.0), p(1.0)]).unwrap();
        assert!(matches!(fgr.run(&two), Err(Error::TooFewCorrespondences { got: 2, .. })));
        let line: Vec<_> = (0..50).map(|i| p(0.1 * i as f64)).collect();
        let collinear = MatchedPoints::new(line.clone(), line).unwrap();
        assert!(!fgr.run(&collinear).unwrap().estimate.valid);
        let same = MatchedPoints::new(vec![p(1.0); 20], vec![p(2.0); 20]).unwrap();
        assert!(!fgr.run(&same).unwrap().estimate.valid);
    }

    #[test]
    fn config_validation() {
        assert!(FgrConfig::tp3d().validate().is_ok());
        let base = FgrConfig::tp3d();
        for bad in [
            FgrConfig { mu_init_m2: 0.0, ..base.clone() },
            FgrConfig { iterations: 0, ..base.clone() },
            FgrConfig { mu_halving_interval: 0, ..base.clone() },
            FgrConfig { inlier_distance_m: f64::NAN, ..base.clone() },
        ] {
            assert!(Fgr::new(bad).is_err());
        }
    }
}
