//! [`TeaserConfig`]: every parameter of the TEASER estimator, with the presets of the
//! reference evaluation and of TEASER++'s own tests (SPEC §4.2, §5).

use crate::error::{Error, Result};

/// How the scale between source and target is handled (SPEC §5 step 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScaleMode {
    /// The scale is 1 (TEASER++'s `estimate_scaling = false`): a pairwise measurement is an
    /// inlier iff `| ‖d_ij‖ − ‖s_ij‖ | ≤ 2·noise_bound·√cbar2`.
    Known,
    /// The scale is estimated by scalar TLS (adaptive voting) over the length ratios of all
    /// `N(N−1)/2` pairwise measurements (TEASER++'s `estimate_scaling = true`). This mode
    /// stores every pairwise ratio and its range, then sorts their interval ends: O(N²)
    /// memory, up to about 64 bytes per pair at peak (0.8 GB at N = 5000), as TEASER++ keeps
    /// all pairs too; [`ScaleMode::Known`] needs none of it.
    Estimate,
}

/// How the maximum clique of the consistency graph is found (SPEC §5 step 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaxCliqueMode {
    /// A provably maximum clique (TEASER++'s `PMC_EXACT`): greedy lower bound, then a
    /// branch and bound over the degeneracy ordering, stopped by
    /// [`TeaserConfig::max_clique_time_limit_s`].
    Exact,
    /// The greedy lower bound only (TEASER++'s `PMC_HEU`): fast, not guaranteed maximum.
    Heuristic,
}

/// Which pairs of max-clique correspondences become rotation measurements (SPEC §5 step 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RotationTimGraph {
    /// `m` measurements for a clique of `m`: consecutive pairs of the sorted clique, closed by
    /// the pair (last, first). TEASER++'s default.
    Chain,
    /// All `m(m−1)/2` pairs of the clique: more robust, quadratic in the clique size.
    Complete,
}

/// Configuration of [`Teaser`](super::Teaser). Build one from a preset and adjust fields with
/// struct-update syntax: `TeaserConfig { noise_bound_m: 0.05, ..TeaserConfig::paper_3dmatch() }`.
///
/// There is no `Default`: the noise bound depends on the data and must be chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct TeaserConfig {
    /// Bound β₀ on the noise of an inlier correspondence, metres (TEASER++'s `noise_bound`).
    /// Positive and finite.
    pub noise_bound_m: f64,
    /// Square of the largest admissible ratio between an inlier's residual and the noise
    /// bound (TEASER++'s `cbar2`), dimensionless. Positive and finite.
    pub cbar2: f64,
    /// Known scale (1) or estimated scale.
    pub scale: ScaleMode,
    /// Exact or heuristic maximum clique.
    pub max_clique: MaxCliqueMode,
    /// Wall-clock limit of the exact clique search, seconds, checked inside the search; when
    /// it is hit the best clique found so far is used. Positive; `f64::INFINITY` for none.
    pub max_clique_time_limit_s: f64,
    /// Rotation measurements from the clique: chain or complete graph.
    pub rotation_tim_graph: RotationTimGraph,
    /// Factor by which GNC multiplies its control parameter μ each iteration, > 1.
    pub rotation_gnc_factor: f64,
    /// Most GNC-TLS iterations, at least 1.
    pub rotation_max_iterations: usize,
    /// GNC-TLS stops when the cost changes by less than this between two iterations, m².
    /// Finite and non-negative.
    pub rotation_cost_threshold_m2: f64,
    /// Refit the rotation and translation by least squares (Kabsch) on the translation
    /// inliers, with a known scale. Not a TEASER++ step: its translation is voted per axis,
    /// coarser than the inliers fix it, and a refinement that starts from the refit
    /// converges in fewer iterations. The presets leave it off (TEASER++'s output).
    pub polish: bool,
}

impl TeaserConfig {
    /// The TEASER++ call of the MS-SVConv evaluation (SPEC §4.2): noise bound 0.1 m,
    /// cbar2 1, known scale, exact max clique with TEASER++'s 3600 s limit, chain rotation
    /// graph, GNC-TLS factor 1.4, 100 iterations, cost threshold 1e-12, no polish.
    pub fn paper_3dmatch() -> Self {
        Self {
            noise_bound_m: 0.1,
            cbar2: 1.0,
            scale: ScaleMode::Known,
            max_clique: MaxCliqueMode::Exact,
            max_clique_time_limit_s: 3600.0,
            rotation_tim_graph: RotationTimGraph::Chain,
            rotation_gnc_factor: 1.4,
            rotation_max_iterations: 100,
            rotation_cost_threshold_m2: 1e-12,
            polish: false,
        }
    }

    /// TEASER++'s library defaults (`RobustRegistrationSolver::Params`) with the given noise
    /// bound: cbar2 1, **estimated** scale, exact max clique, 3600 s, chain graph, GNC-TLS
    /// factor 1.4, 100 iterations, cost threshold 1e-6.
    pub fn library_defaults(noise_bound_m: f64) -> Self {
        Self {
            noise_bound_m,
            scale: ScaleMode::Estimate,
            rotation_cost_threshold_m2: 1e-6,
            ..Self::paper_3dmatch()
        }
    }

    /// The settings of TEASER++'s `registration-benchmark.cc` (the `benchmark_{1..6}` cases):
    /// the library defaults with the case's noise bound and cost threshold 1e-12.
    pub fn teaser_benchmark(noise_bound_m: f64) -> Self {
        Self { rotation_cost_threshold_m2: 1e-12, ..Self::library_defaults(noise_bound_m) }
    }

    /// `β₀·√cbar2`, metres: the per-axis translation range and half the pairwise bound.
    pub fn inlier_range_m(&self) -> f64 {
        self.noise_bound_m * self.cbar2.sqrt()
    }

    /// Checks every field against the range its documentation states.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let invalid = |name: &'static str, value: String, reason: &'static str| {
            Err(Error::InvalidConfig { name, value, reason })
        };
        let positive_finite = |v: f64| v.is_finite() && v > 0.0;
        if !positive_finite(self.noise_bound_m) {
            return invalid(
                "TeaserConfig::noise_bound_m",
                self.noise_bound_m.to_string(),
                "must be positive and finite",
            );
        }
        if !positive_finite(self.cbar2) {
            return invalid(
                "TeaserConfig::cbar2",
                self.cbar2.to_string(),
                "must be positive and finite",
            );
        }
        let limit = self.max_clique_time_limit_s;
        if limit.is_nan() || limit <= 0.0 {
            return invalid(
                "TeaserConfig::max_clique_time_limit_s",
                limit.to_string(),
                "must be positive (infinity for no limit)",
            );
        }
        let factor = self.rotation_gnc_factor;
        if !(factor.is_finite() && factor > 1.0) {
            return invalid(
                "TeaserConfig::rotation_gnc_factor",
                factor.to_string(),
                "must be finite and greater than 1 (μ must grow)",
            );
        }
        if self.rotation_max_iterations == 0 {
            return invalid(
                "TeaserConfig::rotation_max_iterations",
                "0".into(),
                "must be at least 1",
            );
        }
        let threshold = self.rotation_cost_threshold_m2;
        if !(threshold.is_finite() && threshold >= 0.0) {
            return invalid(
                "TeaserConfig::rotation_cost_threshold_m2",
                threshold.to_string(),
                "must be finite and non-negative",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_match_the_spec() {
        let paper = TeaserConfig::paper_3dmatch();
        assert!(paper.validate().is_ok());
        assert_eq!(paper.scale, ScaleMode::Known);
        assert!((paper.inlier_range_m() - 0.1).abs() < 1e-15);
        assert!(TeaserConfig::library_defaults(0.01).validate().is_ok());
        let bench = TeaserConfig::teaser_benchmark(1e-5);
        assert!(bench.validate().is_ok());
        assert_eq!(bench.scale, ScaleMode::Estimate);
        assert!(bench.rotation_cost_threshold_m2 < 1e-11);
        let unlimited = TeaserConfig { max_clique_time_limit_s: f64::INFINITY, ..paper.clone() };
        assert!(unlimited.validate().is_ok());
    }

    #[test]
    fn rejects_out_of_range_fields() {
        let base = TeaserConfig::paper_3dmatch();
        let bad = [
            TeaserConfig { noise_bound_m: 0.0, ..base.clone() },
            TeaserConfig { noise_bound_m: f64::NAN, ..base.clone() },
            TeaserConfig { cbar2: -1.0, ..base.clone() },
            TeaserConfig { max_clique_time_limit_s: 0.0, ..base.clone() },
            TeaserConfig { rotation_gnc_factor: 1.0, ..base.clone() },
            TeaserConfig { rotation_max_iterations: 0, ..base.clone() },
            TeaserConfig { rotation_cost_threshold_m2: -1e-9, ..base.clone() },
        ];
        for config in bad {
            assert!(matches!(config.validate(), Err(Error::InvalidConfig { .. })), "{config:?}");
        }
    }
}
