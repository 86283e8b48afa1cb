//! SC²-PCR (Chen et al., "SC²-PCR: A Second Order Spatial Compatibility for Efficient and
//! Robust Point Cloud Registration", CVPR 2022): a training-free estimator for matches with
//! very few inliers (low overlap), built on the *second-order* compatibility of
//! correspondences.
//!
//! Two correspondences are compatible when they preserve the distance between their points
//! (`|‖sᵢ − sⱼ‖ − ‖tᵢ − tⱼ‖| < d`); the second-order compatibility of a compatible pair counts
//! the correspondences compatible with both. Outliers are compatible with each other by
//! chance, but rarely share many compatible neighbours, so the second order separates
//! inliers at ratios where a maximum clique or a RANSAC consensus is made of outliers.
//!
//! Steps, as the paper's:
//! 1. the compatibility graph, as one bit set per correspondence (N² / 64 words);
//! 2. seeds: each correspondence scored by its row sum of second-order compatibility, kept
//!    if no correspondence within `nms_radius_m` (in the source) scores higher, the best
//!    `seed_ratio · N`;
//! 3. per seed, its consensus: the `consensus_size` correspondences of highest second-order
//!    compatibility with it, weighted by the leading eigenvector of their own second-order
//!    compatibility matrix, and a weighted Kabsch fit;
//! 4. each hypothesis refitted on its inliers among all correspondences, and the one with the
//!    most inliers (then the smallest summed truncated residual) kept.
//!
//! Deterministic: no random choice, and the per-seed work is collected in seed order.

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator};
use nalgebra::{DMatrix, DVector, Point3};
use rayon::prelude::*;

use crate::compatibility::{
    Compatibility, Hypothesis, Stages, best_estimate, distinct_estimates, refit,
};
use crate::error::{Error, Result};
use crate::kabsch::kabsch_weighted;

/// Fewest correspondences a rigid fit needs.
pub const MIN_CORRESPONDENCES: usize = 3;

/// Parameters of [`Sc2`], lengths in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Sc2Config {
    /// Two correspondences are compatible when the distances between their points differ by
    /// less than this (the paper's `d_thr`).
    pub compatibility_m: f64,
    /// A correspondence is an inlier of a transform within this distance.
    pub inlier_distance_m: f64,
    /// Seeds: at most this fraction of the correspondences (at least one seed).
    pub seed_ratio: f64,
    /// Correspondences in a seed's consensus set, the seed included.
    pub consensus_size: usize,
    /// Non-maximum suppression radius of the seeds, in the source cloud.
    pub nms_radius_m: f64,
}

impl Sc2Config {
    /// The paper's 3DMatch settings (FPFH or learned matches at a 2.5–5 cm grid):
    /// `d_thr` 0.1 m, inliers within 0.1 m, 10 % seeds, consensus of 20, NMS within 0.1 m.
    pub fn paper_3dmatch() -> Self {
        Self {
            compatibility_m: 0.1,
            inlier_distance_m: 0.1,
            seed_ratio: 0.1,
            consensus_size: 20,
            nms_radius_m: 0.1,
        }
    }

    /// [`Sc2Config::paper_3dmatch`] with every length scaled by `base_voxel_m / 0.025`.
    pub fn scaled_to_voxel(base_voxel_m: f64) -> Self {
        let k = base_voxel_m / 0.025;
        let paper = Self::paper_3dmatch();
        Self {
            compatibility_m: paper.compatibility_m * k,
            inlier_distance_m: paper.inlier_distance_m * k,
            nms_radius_m: paper.nms_radius_m * k,
            ..paper
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::InvalidConfig {
                    name,
                    value: v.to_string(),
                    reason: "must be positive and finite",
                })
            }
        };
        positive("Sc2Config::compatibility_m", self.compatibility_m)?;
        positive("Sc2Config::inlier_distance_m", self.inlier_distance_m)?;
        positive("Sc2Config::nms_radius_m", self.nms_radius_m)?;
        if !(self.seed_ratio > 0.0 && self.seed_ratio <= 1.0) {
            return Err(Error::InvalidConfig {
                name: "Sc2Config::seed_ratio",
                value: self.seed_ratio.to_string(),
                reason: "must be in (0, 1]",
            });
        }
        if self.consensus_size < MIN_CORRESPONDENCES {
            return Err(Error::InvalidConfig {
                name: "Sc2Config::consensus_size",
                value: self.consensus_size.to_string(),
                reason: "must be at least 3",
            });
        }
        Ok(())
    }
}

/// The SC²-PCR estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Sc2 {
    config: Sc2Config,
}

impl Sc2 {
    /// An estimator with `config`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`Sc2Config::validate`].
    pub fn new(config: Sc2Config) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &Sc2Config {
        &self.config
    }

    /// The seeds: local maxima of the second-order score within the NMS radius, best first,
    /// at most `seed_ratio · n` (at least one).
    fn seeds(&self, src: &[Point3<f64>], graph: &Compatibility) -> Vec<usize> {
        let n = src.len();
        let score = graph.second_order_degrees();
        let r2 = self.config.nms_radius_m * self.config.nms_radius_m;
        let mut seeds: Vec<usize> = (0..n)
            .into_par_iter()
            .filter(|&i| {
                score[i] > 0
                    && (0..n).all(|j| {
                        j == i
                            || (src[i] - src[j]).norm_squared() >= r2
                            || score[j] < score[i]
                            || (score[j] == score[i] && j > i)
                    })
            })
            .collect();
        seeds.sort_by(|&a, &b| score[b].cmp(&score[a]).then(a.cmp(&b)));
        let keep = ((self.config.seed_ratio * n as f64).ceil() as usize).max(1);
        seeds.truncate(keep);
        seeds
    }

    /// The hypothesis of `seed`, or `None` when its consensus cannot be fitted.
    fn hypothesis(
        &self,
        seed: usize,
        src: &[Point3<f64>],
        tgt: &[Point3<f64>],
        graph: &Compatibility,
    ) -> Option<Hypothesis> {
        let mut ranked: Vec<(u32, usize)> =
            graph.neighbours(seed).map(|j| (graph.common(seed, j), j)).collect();
        ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut set: Vec<usize> = std::iter::once(seed)
            .chain(ranked.into_iter().map(|(_, j)| j))
            .take(self.config.consensus_size)
            .collect();
        if set.len() < MIN_CORRESPONDENCES {
            return None;
        }
        let weights = leading_eigenvector(&local_second_order(&set, graph));
        let fit_src: Vec<Point3<f64>> = set.iter().map(|&k| src[k]).collect();
        let fit_tgt: Vec<Point3<f64>> = set.iter().map(|&k| tgt[k]).collect();
        let t = kabsch_weighted(&fit_src, &fit_tgt, weights.as_slice()).ok()?;
        let (t, inliers, score) = refit(t, src, tgt, self.config.inlier_distance_m)?;
        set.sort_unstable();
        Some(Hypothesis { t, inliers, score, support: set.into_iter().map(|k| k as u32).collect() })
    }
}

impl Sc2 {
    /// Every seed's hypothesis that could be fitted, best first: most inliers, then the best
    /// truncated score, then the better seed (deterministic).
    fn ranked(&self, matches: &MatchedPoints) -> Result<Vec<Hypothesis>> {
        const OP: &str = "Sc2::estimate";
        crate::error::check_matches(OP, matches, MIN_CORRESPONDENCES)?;
        let (src, tgt) = (matches.src(), matches.tgt());
        let graph = Compatibility::build(src, tgt, self.config.compatibility_m);
        let seeds = self.seeds(src, &graph);
        let mut hypotheses: Vec<Hypothesis> = seeds
            .par_iter()
            .map(|&s| self.hypothesis(s, src, tgt, &graph))
            .collect::<Vec<_>>()
            .into_iter()
            .flatten()
            .collect();
        // Stable: among equals the better-ranked seed stays first.
        hypotheses.sort_by(|a, b| {
            b.inliers.len().cmp(&a.inliers.len()).then(b.score.total_cmp(&a.score))
        });
        tracing::debug!(seeds = seeds.len(), found = hypotheses.len(), "sc2 finished");
        Ok(hypotheses)
    }
}

/// The second-order compatibility matrix of the correspondences in `set`, among themselves:
/// `M_ab = C_ab · Σ_c∈set C_ac C_cb`.
fn local_second_order(set: &[usize], graph: &Compatibility) -> DMatrix<f64> {
    let m = set.len();
    let c = DMatrix::from_fn(m, m, |a, b| f64::from(u8::from(a != b && graph.has(set[a], set[b]))));
    let c2 = &c * &c;
    c.component_mul(&c2)
}

/// The non-negative leading eigenvector of a symmetric non-negative matrix by power
/// iteration; all ones when the matrix is zero (every consensus member weighs the same).
fn leading_eigenvector(m: &DMatrix<f64>) -> DVector<f64> {
    let mut v = DVector::from_element(m.nrows(), 1.0);
    for _ in 0..30 {
        let next = m * &v;
        let norm = next.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return DVector::from_element(m.nrows(), 1.0);
        }
        v = next / norm;
    }
    v
}

/// The stages of an estimate: the seed's consensus, then the inliers.
const STAGES: Stages = Stages { support: "consensus", inliers: "sc2" };

impl RobustEstimator for Sc2 {
    type Error = Error;

    fn name(&self) -> &str {
        "sc2"
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate> {
        Ok(best_estimate(self.ranked(matches)?, STAGES))
    }

    /// Every seed's hypothesis, best first, near-duplicates of a better one dropped.
    fn hypotheses(&self, matches: &MatchedPoints, max: usize) -> Result<Vec<Estimate>> {
        let ranked = self.ranked(matches)?;
        Ok(distinct_estimates(ranked, max, self.config.inlier_distance_m, STAGES))
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
    use nalgebra::{Isometry3, Vector3};

    use super::*;

    /// Six inliers of a known motion (a tetrahedron and two more points, 1–2 m apart) and
    /// four outliers whose targets preserve no distance: compatible with nothing.
    fn hand_built() -> (MatchedPoints, Isometry3<f64>) {
        let truth = Isometry3::new(Vector3::new(0.5, -1.0, 2.0), Vector3::new(0.2, -0.4, 0.9));
        let inlier_src = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.5, 0.0, 0.0),
            Point3::new(0.0, 1.7, 0.0),
            Point3::new(0.0, 0.0, 1.9),
            Point3::new(1.2, 1.1, 0.4),
            Point3::new(-0.8, 0.6, 1.3),
        ];
        let mut src: Vec<Point3<f64>> = inlier_src.to_vec();
        let mut tgt: Vec<Point3<f64>> = inlier_src.iter().map(|p| truth * p).collect();
        // Outliers far from everything, with targets that preserve no distance.
        for k in 0..4 {
            let s = Point3::new(10.0 + 3.0 * k as f64, -5.0, 2.0 * k as f64);
            src.push(s);
            tgt.push(Point3::new(-20.0 - 7.0 * k as f64, 9.0 * k as f64, 1.0));
        }
        (MatchedPoints::new(src, tgt).unwrap(), truth)
    }

    #[test]
    fn the_hand_built_graph_has_the_inliers_as_a_clique_and_one_seed_among_them() {
        let (matches, truth) = hand_built();
        let graph = Compatibility::build(matches.src(), matches.tgt(), 0.05);
        for i in 0..6 {
            assert_eq!(
                graph.neighbours(i).collect::<Vec<_>>(),
                (0..6).filter(|&j| j != i).collect::<Vec<_>>()
            );
            // Second order: each pair of inliers shares the other four.
            for j in (0..6).filter(|&j| j != i) {
                assert_eq!(graph.common(i, j), 4);
            }
        }
        for o in 6..10 {
            assert_eq!(graph.neighbours(o).count(), 0, "outlier {o} is compatible with nothing");
        }
        let sc2 =
            Sc2::new(Sc2Config { nms_radius_m: 100.0, ..Sc2Config::paper_3dmatch() }).unwrap();
        // Within an NMS radius covering the inliers, the six tie and the first one is the seed.
        assert_eq!(sc2.seeds(matches.src(), &graph), vec![0]);
        let est = sc2.estimate(&matches).unwrap();
        assert!(est.valid);
        assert_eq!(est.inliers, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(est.stages[0].inliers, vec![0, 1, 2, 3, 4, 5], "the seed's consensus");
        assert!(rotation_error_deg(&est.t_tgt_from_src, &truth) < 1e-9);
        assert!(translation_error_m(&est.t_tgt_from_src, &truth) < 1e-9);
    }

    #[test]
    fn ranked_hypotheses_start_with_the_estimate_and_are_distinct_motions() {
        let problem = crate::testkit::synthetic_matches(
            &crate::testkit::SyntheticMatchesConfig::cube(300, 0.9, 4),
        )
        .unwrap();
        let sc2 = Sc2::new(Sc2Config {
            compatibility_m: 0.05,
            inlier_distance_m: 0.05,
            ..Sc2Config::paper_3dmatch()
        })
        .unwrap();
        let best = sc2.estimate(&problem.matches).unwrap();
        let all = sc2.hypotheses(&problem.matches, 8).unwrap();
        assert!(!all.is_empty() && all.len() <= 8);
        assert_eq!(all[0], best);
        for (i, a) in all.iter().enumerate() {
            assert!(a.valid);
            for b in &all[i + 1..] {
                assert!(!crate::compatibility::same_motion(
                    &a.t_tgt_from_src,
                    &b.t_tgt_from_src,
                    0.05
                ));
                assert!(b.inliers.len() <= a.inliers.len(), "ranked by inliers");
            }
        }
        assert_eq!(sc2.hypotheses(&problem.matches, 1).unwrap(), vec![best]);
    }

    #[test]
    fn no_compatible_pair_is_an_invalid_estimate_and_bad_input_an_error() {
        let src: Vec<Point3<f64>> =
            (0..5).map(|k| Point3::new(k as f64, 0.5 * (k * k) as f64, 0.0)).collect();
        let tgt: Vec<Point3<f64>> =
            (0..5).map(|k| Point3::new(-3.0 * k as f64, 0.0, 7.0 * (k * k) as f64)).collect();
        let sc2 = Sc2::new(Sc2Config::paper_3dmatch()).unwrap();
        let est = sc2.estimate(&MatchedPoints::new(src.clone(), tgt.clone()).unwrap()).unwrap();
        assert!(!est.valid && est.inliers.is_empty());
        let two = MatchedPoints::new(src[..2].to_vec(), tgt[..2].to_vec()).unwrap();
        assert!(sc2.estimate(&two).is_err());
        for bad in [
            Sc2Config { compatibility_m: 0.0, ..Sc2Config::paper_3dmatch() },
            Sc2Config { inlier_distance_m: f64::NAN, ..Sc2Config::paper_3dmatch() },
            Sc2Config { seed_ratio: 0.0, ..Sc2Config::paper_3dmatch() },
            Sc2Config { seed_ratio: 1.5, ..Sc2Config::paper_3dmatch() },
            Sc2Config { consensus_size: 2, ..Sc2Config::paper_3dmatch() },
            Sc2Config { nms_radius_m: -1.0, ..Sc2Config::paper_3dmatch() },
        ] {
            assert!(Sc2::new(bad).is_err());
        }
        let scaled = Sc2Config::scaled_to_voxel(0.05);
        assert!(
            (scaled.compatibility_m - 0.2).abs() < 1e-12
                && (scaled.nms_radius_m - 0.2).abs() < 1e-12
        );
    }
}
