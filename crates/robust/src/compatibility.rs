//! The pairwise compatibility of correspondences, shared by the compatibility-based
//! estimators (SC²-PCR, MAC): two correspondences are compatible when they preserve the
//! distance between their points, and a hypothesis is scored on all correspondences.

use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

use crate::kabsch::kabsch;

/// Fewest correspondences a rigid fit needs.
const MIN_FIT: usize = 3;

/// The compatibility graph as bit sets: `rows[i]` has bit `j` set when `i` and `j` are
/// compatible (never `i` itself).
pub(crate) struct Compatibility {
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
        Self { words, bits }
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
        self.row(i).iter().enumerate().flat_map(|(w, &word)| {
            (0..64).filter(move |b| word >> b & 1 == 1).map(move |b| w * 64 + b)
        })
    }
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
