//! The pairwise compatibility of correspondences, shared by the compatibility-based
//! estimators (SC²-PCR, MAC): two correspondences are compatible when they preserve the
//! distance between their points, and a hypothesis is scored on all correspondences.

use msreg_geometry::ports::{Estimate, StageInliers};
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

use crate::kabsch::kabsch;

/// Fewest correspondences a rigid fit needs.
const MIN_FIT: usize = 3;

/// The compatibility graph as bit sets: `rows[i]` has bit `j` set when `i` and `j` are
/// compatible (never `i` itself).
pub(crate) struct Compatibility {
    len: usize,
    words: usize,
    bits: Vec<u64>,
}

impl Compatibility {
    pub(crate) fn build(src: &[Point3<f64>], tgt: &[Point3<f64>], limit_m: f64) -> Self {
        let n = src.len();
        let words = n.div_ceil(64);
        let bits: Vec<u64> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let mut row = vec![0u64; words];
                for j in 0..n {
                    if j != i
                        && ((src[i] - src[j]).norm() - (tgt[i] - tgt[j]).norm()).abs() < limit_m
                    {
                        row[j / 64] |= 1 << (j % 64);
                    }
                }
                row
            })
            .collect();
        Self { len: n, words, bits }
    }

    /// Words per row.
    pub(crate) fn words(&self) -> usize {
        self.words
    }

    pub(crate) fn row(&self, i: usize) -> &[u64] {
        &self.bits[i * self.words..(i + 1) * self.words]
    }

    pub(crate) fn has(&self, i: usize, j: usize) -> bool {
        self.row(i)[j / 64] >> (j % 64) & 1 == 1
    }

    /// Correspondences compatible with both `i` and `j`.
    pub(crate) fn common(&self, i: usize, j: usize) -> u32 {
        self.row(i).iter().zip(self.row(j)).map(|(a, b)| (a & b).count_ones()).sum()
    }

    /// The neighbours of `i`, ascending.
    pub(crate) fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        set_bits(self.row(i))
    }

    /// Each correspondence's second-order degree: the sum over its neighbours of the
    /// correspondences compatible with both (SC²-PCR's seed score, MAC's node ranking).
    pub(crate) fn second_order_degrees(&self) -> Vec<u64> {
        (0..self.len)
            .into_par_iter()
            .map(|i| self.neighbours(i).map(|j| u64::from(self.common(i, j))).sum())
            .collect()
    }
}

/// The set bits of a bit set, ascending.
pub(crate) fn set_bits(set: &[u64]) -> impl Iterator<Item = usize> + '_ {
    set.iter().enumerate().flat_map(|(w, &word)| {
        let mut rest = word;
        std::iter::from_fn(move || {
            (rest != 0).then(|| {
                let b = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                w * 64 + b
            })
        })
    })
}

/// `t`'s inliers among all correspondences (residual below `inlier_distance_m`), refitted
/// on them once: `(transform, inliers, truncated score)` with the score `Σ 1 − r² / d²` over
/// the inliers, or `None` with fewer than three inliers or inliers that fix no rotation.
pub(crate) fn refit(
    t: Isometry3<f64>,
    src: &[Point3<f64>],
    tgt: &[Point3<f64>],
    inlier_distance_m: f64,
) -> Option<(Isometry3<f64>, Vec<u32>, f64)> {
    let d2 = inlier_distance_m * inlier_distance_m;
    let inliers_of = |t: &Isometry3<f64>| -> (Vec<u32>, f64) {
        let mut score = 0.0;
        let inliers = (0..src.len())
            .filter(|&k| {
                let r2 = (tgt[k] - t * src[k]).norm_squared();
                if r2 < d2 {
                    score += 1.0 - r2 / d2;
                    true
                } else {
                    false
                }
            })
            .map(|k| k as u32)
            .collect();
        (inliers, score)
    };
    let (first, _) = inliers_of(&t);
    if first.len() < MIN_FIT {
        return None;
    }
    let a: Vec<Point3<f64>> = first.iter().map(|&k| src[k as usize]).collect();
    let b: Vec<Point3<f64>> = first.iter().map(|&k| tgt[k as usize]).collect();
    // Collinear or coincident inliers do not fix a rotation: no hypothesis.
    let refined = kabsch(&a, &b).ok()?;
    let (inliers, score) = inliers_of(&refined);
    (inliers.len() >= MIN_FIT).then_some((refined, inliers, score))
}

/// A hypothesis of a compatibility-based estimator and how well all correspondences agree
/// with it.
#[derive(Debug, Clone)]
pub(crate) struct Hypothesis {
    pub(crate) t: Isometry3<f64>,
    pub(crate) inliers: Vec<u32>,
    /// [`refit`]'s truncated score (higher is better).
    pub(crate) score: f64,
    /// The correspondences it was fitted on (a seed's consensus, a clique), ascending.
    pub(crate) support: Vec<u32>,
}

/// The stage names of a compatibility-based estimator's estimates: the correspondences a
/// hypothesis was fitted on, then its inliers.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stages {
    pub(crate) support: &'static str,
    pub(crate) inliers: &'static str,
}

impl Hypothesis {
    fn into_estimate(self, stages: Stages) -> Estimate {
        Estimate {
            t_tgt_from_src: self.t,
            valid: true,
            stages: vec![
                StageInliers { stage: stages.support, inliers: self.support },
                StageInliers { stage: stages.inliers, inliers: self.inliers.clone() },
            ],
            inliers: self.inliers,
        }
    }
}

/// No hypothesis: the identity, invalid, with an empty inlier stage.
fn invalid_estimate(stages: Stages) -> Estimate {
    Estimate {
        t_tgt_from_src: Isometry3::identity(),
        valid: false,
        stages: vec![StageInliers { stage: stages.inliers, inliers: Vec::new() }],
        inliers: Vec::new(),
    }
}

/// Whether two hypotheses are one motion: within 1° and `distance_m` of each other.
pub(crate) fn same_motion(a: &Isometry3<f64>, b: &Isometry3<f64>, distance_m: f64) -> bool {
    let d = a.inverse() * b;
    d.rotation.angle().to_degrees() < 1.0 && d.translation.vector.norm() < distance_m
}

/// The estimate of the best of `ranked` (best first), or the invalid identity when empty.
pub(crate) fn best_estimate(ranked: Vec<Hypothesis>, stages: Stages) -> Estimate {
    ranked.into_iter().next().map_or_else(|| invalid_estimate(stages), |h| h.into_estimate(stages))
}

/// The estimates of the first `max` (at least one) of `ranked` that are not the same motion
/// as a better one ([`same_motion`] within `distance_m`); the invalid identity when empty.
pub(crate) fn distinct_estimates(
    ranked: Vec<Hypothesis>,
    max: usize,
    distance_m: f64,
    stages: Stages,
) -> Vec<Estimate> {
    if ranked.is_empty() {
        return vec![invalid_estimate(stages)];
    }
    let mut kept: Vec<Hypothesis> = Vec::new();
    for h in ranked {
        if kept.len() >= max.max(1) {
            break;
        }
        if !kept.iter().any(|k| same_motion(&k.t, &h.t, distance_m)) {
            kept.push(h);
        }
    }
    kept.into_iter().map(|h| h.into_estimate(stages)).collect()
}
