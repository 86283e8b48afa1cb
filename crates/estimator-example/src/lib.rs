//! # msreg-estimator-example
//!
//! A robust estimator written outside `msreg-robust`, as a contributor would
//! (docs/estimators.md): it implements the `RobustEstimator` port of `msreg-geometry` and its
//! tests run the conformance suite `msreg-robust` exports (`tests/conformance.rs`).
//!
//! [`GreedyClique`]: two correspondences are *compatible* when they preserve the distance
//! between their points (`| ‖sᵢ − sⱼ‖ − ‖tᵢ − tⱼ‖ | ≤ 2β`, β the noise bound), as a rigid
//! motion does. Starting from the correspondence with the most compatible partners, it grows
//! a clique greedily (partners in decreasing degree, each kept if compatible with every member
//! so far), fits Kabsch to the clique, and refits on every correspondence within β of that
//! fit. A single greedy clique, not TEASER's maximum clique: simple, deterministic, and it
//! gives up earlier (its survival row is in `tests/conformance.rs`).

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use msreg_robust::kabsch;
use nalgebra::{Isometry3, Point3};

/// What [`GreedyClique`] rejects.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The noise bound is not a finite positive length.
    #[error("the noise bound must be a positive length in metres, got {0}")]
    NoiseBound(f64),
    /// Kabsch could not fit the clique (coincident or collinear points).
    #[error(transparent)]
    Fit(#[from] msreg_robust::Error),
}

/// Greedy compatibility clique + Kabsch (see the crate documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct GreedyClique {
    noise_bound_m: f64,
}

impl GreedyClique {
    /// An estimator whose inliers lie within `noise_bound_m` of the fit.
    ///
    /// # Errors
    /// [`Error::NoiseBound`] unless `noise_bound_m` is finite and positive.
    pub fn new(noise_bound_m: f64) -> Result<Self, Error> {
        if noise_bound_m.is_finite() && noise_bound_m > 0.0 {
            Ok(Self { noise_bound_m })
        } else {
            Err(Error::NoiseBound(noise_bound_m))
        }
    }

    fn compatible(&self, m: &MatchedPoints, i: usize, j: usize) -> bool {
        let d_src = (m.src()[i] - m.src()[j]).norm();
        let d_tgt = (m.tgt()[i] - m.tgt()[j]).norm();
        (d_src - d_tgt).abs() <= 2.0 * self.noise_bound_m
    }

    /// The greedy clique, members in the order they joined.
    fn clique(&self, m: &MatchedPoints) -> Vec<usize> {
        let n = m.len();
        let neighbours: Vec<Vec<usize>> = (0..n)
            .map(|i| (0..n).filter(|&j| j != i && self.compatible(m, i, j)).collect())
            .collect();
        // Ties go to the lower index, so the result does not depend on anything but the input.
        let Some(seed) = (0..n).max_by_key(|&i| (neighbours[i].len(), std::cmp::Reverse(i))) else {
            return Vec::new();
        };
        let mut candidates = neighbours[seed].clone();
        candidates.sort_by_key(|&j| (std::cmp::Reverse(neighbours[j].len()), j));
        let mut clique = vec![seed];
        for j in candidates {
            if clique.iter().all(|&k| self.compatible(m, j, k)) {
                clique.push(j);
            }
        }
        clique
    }

    fn within_bound(&self, m: &MatchedPoints, t: &Isometry3<f64>) -> Vec<u32> {
        (0..m.len())
            .filter(|&i| (t * m.src()[i] - m.tgt()[i]).norm() <= self.noise_bound_m)
            .map(|i| i as u32)
            .collect()
    }
}

fn fit(
    m: &MatchedPoints,
    members: impl Iterator<Item = usize> + Clone,
) -> Result<Isometry3<f64>, Error> {
    let pick = |pts: &[Point3<f64>]| members.clone().map(|i| pts[i]).collect::<Vec<_>>();
    Ok(kabsch(&pick(m.src()), &pick(m.tgt()))?)
}

impl RobustEstimator for GreedyClique {
    type Error = Error;

    fn name(&self) -> &str {
        "greedy-clique"
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate, Error> {
        let invalid = |inliers: Vec<u32>| Estimate {
            t_tgt_from_src: Isometry3::identity(),
            stages: vec![StageInliers { stage: "refit", inliers: inliers.clone() }],
            inliers,
            valid: false,
        };
        let mut clique = self.clique(matches);
        // Fewer than three members fix no rotation: no transform, not an error.
        if clique.len() < 3 {
            return Ok(invalid(Vec::new()));
        }
        let t_clique = fit(matches, clique.iter().copied())?;
        let inliers = self.within_bound(matches, &t_clique);
        if inliers.len() < 3 {
            return Ok(invalid(inliers));
        }
        let t_tgt_from_src = fit(matches, inliers.iter().map(|&i| i as usize))?;
        let inliers = self.within_bound(matches, &t_tgt_from_src);
        clique.sort_unstable();
        Ok(Estimate {
            t_tgt_from_src,
            valid: inliers.len() >= 3,
            stages: vec![
                StageInliers {
                    stage: "clique",
                    inliers: clique.iter().map(|&i| i as u32).collect(),
                },
                StageInliers { stage: "refit", inliers: inliers.clone() },
            ],
            inliers,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_built_set_keeps_the_rigid_four_and_drops_the_liar() {
        // Four corners of a tetrahedron moved by 1 m along x, and a fifth match that lies.
        let src = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.5, 0.5, 0.5),
        ];
        let mut tgt: Vec<_> = src.iter().map(|p| p + nalgebra::Vector3::x()).collect();
        tgt[4] = Point3::new(-3.0, 2.0, 0.0);
        let matches = MatchedPoints::new(src, tgt).unwrap();
        let e = GreedyClique::new(0.01).unwrap().estimate(&matches).unwrap();
        assert!(e.valid);
        assert_eq!(e.inliers, vec![0, 1, 2, 3]);
        assert!((e.t_tgt_from_src.translation.vector - nalgebra::Vector3::x()).norm() < 1e-9);
        assert!(GreedyClique::new(0.0).is_err());
    }
}
