//! Feature-match recall (../shared/SPEC.md §4.1 steps 3–5): per pair, the inlier ratio
//! ("hit ratio") of mutual nearest-neighbour matches in descriptor space between random
//! subsets of the two clouds; over pairs, the fraction whose ratio exceeds τ2.

use msreg_geometry::Descriptors;
use msreg_geometry::matcher::nearest_both_ways;
use nalgebra::{Isometry3, Point3};
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};

/// Parameters of [`pair_match_stats`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FmrConfig {
    /// Random points drawn in each cloud, independently (all points where a cloud has fewer).
    pub num_points: usize,
    /// τ1: a match is an inlier iff `‖T_gt x_s − x_t‖ < inlier_threshold_m`.
    pub inlier_threshold_m: f64,
    /// Seed of the random subsets.
    pub seed: u64,
}

impl FmrConfig {
    /// The paper's protocol: 5000 points per cloud, τ1 = 0.1 m.
    pub fn paper(seed: u64) -> Self {
        Self { num_points: 5000, inlier_threshold_m: 0.1, seed }
    }
}

/// τ2 of the paper: a pair counts as recalled iff its inlier ratio exceeds 0.05.
pub const PAPER_INLIER_RATIO_THRESHOLD: f64 = 0.05;

/// The matches of one pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMatchStats {
    /// Mutual nearest-neighbour matches between the two subsets.
    pub matches: usize,
    /// Matches within τ1 under the ground truth.
    pub inliers: usize,
    /// `inliers / matches`; 0 where there is no match (TP3D's NaN, which fails every `> τ2`
    /// test, so the recall is the same).
    pub inlier_ratio: f64,
}

/// The mutual matches of one pair and their inlier ratio.
///
/// Draws `config.num_points` indices without replacement in the source, then in the target,
/// from one `ChaCha8Rng` seeded with `config.seed`; matches every sampled source descriptor to
/// its nearest sampled target descriptor (L2) and keeps it iff that target's nearest sampled
/// source descriptor is the same point (the mutual test, `sym=True`). A match `(s, t)` is an
/// inlier iff `‖t_tgt_from_src · src_points[s] − tgt_points[t]‖ < config.inlier_threshold_m`.
///
/// # Errors
/// [`Error::InvalidInput`] if a cloud's point and descriptor counts differ, a cloud is empty,
/// `num_points` is 0 or τ1 is not positive and finite; [`Error::Geometry`] if the descriptor
/// dimensions differ.
pub fn pair_match_stats(
    src_points: &[Point3<f64>],
    src_descriptors: &Descriptors,
    tgt_points: &[Point3<f64>],
    tgt_descriptors: &Descriptors,
    t_tgt_from_src: &Isometry3<f64>,
    config: &FmrConfig,
) -> Result<PairMatchStats> {
    for (what, points, descriptors) in
        [("source", src_points, src_descriptors), ("target", tgt_points, tgt_descriptors)]
    {
        if points.len() != descriptors.len() {
            return Err(Error::InvalidInput {
                what: "descriptors",
                reason: format!(
                    "{what}: {} points but {} descriptors",
                    points.len(),
                    descriptors.len()
                ),
            });
        }
        if points.is_empty() {
            return Err(Error::InvalidInput {
                what: "points",
                reason: format!("{what} cloud is empty"),
            });
        }
    }
    if config.num_points == 0 {
        return Err(Error::InvalidInput { what: "num_points", reason: "must be positive".into() });
    }
    let tau1 = config.inlier_threshold_m;
    if !(tau1.is_finite() && tau1 > 0.0) {
        return Err(Error::InvalidInput {
            what: "inlier_threshold_m",
            reason: format!("{tau1} is not positive and finite"),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let src_ids = random_subset(src_points.len(), config.num_points, &mut rng);
    let tgt_ids = random_subset(tgt_points.len(), config.num_points, &mut rng);
    let a = src_descriptors.select(&to_u32(&src_ids)?)?;
    let b = tgt_descriptors.select(&to_u32(&tgt_ids)?)?;
    let nn = nearest_both_ways(&a, &b)?;
    let (mut matches, mut inliers) = (0, 0);
    for (i, &j) in nn.src_to_tgt.iter().enumerate() {
        let j = j as usize;
        if nn.tgt_to_src[j] as usize != i {
            continue;
        }
        matches += 1;
        let moved = t_tgt_from_src * src_points[src_ids[i]];
        if (moved - tgt_points[tgt_ids[j]]).norm() < tau1 {
            inliers += 1;
        }
    }
    let inlier_ratio = if matches == 0 { 0.0 } else { inliers as f64 / matches as f64 };
    Ok(PairMatchStats { matches, inliers, inlier_ratio })
}

/// Feature-match recall: the fraction of pairs whose inlier ratio is strictly above `tau2`.
///
/// # Errors
/// [`Error::InvalidInput`] if `ratios` is empty or `tau2` is not finite.
pub fn feature_match_recall(ratios: &[f64], tau2: f64) -> Result<f64> {
    if ratios.is_empty() {
        return Err(Error::InvalidInput { what: "ratios", reason: "no pair".into() });
    }
    if !tau2.is_finite() {
        return Err(Error::InvalidInput { what: "tau2", reason: format!("{tau2} is not finite") });
    }
    let recalled = ratios.iter().filter(|&&r| r > tau2).count();
    Ok(recalled as f64 / ratios.len() as f64)
}

/// [`feature_match_recall`] at every threshold of `tau2s` (the FMR-against-τ2 curve).
///
/// # Errors
/// As [`feature_match_recall`].
pub fn feature_match_recall_curve(ratios: &[f64], tau2s: &[f64]) -> Result<Vec<f64>> {
    tau2s.iter().map(|&t| feature_match_recall(ratios, t)).collect()
}

/// `[ratio > tau2]` as 0 / 1 per pair, the per-pair values to average per scene with
/// [`super::averages`].
pub fn recalled_flags(ratios: &[f64], tau2: f64) -> Vec<f64> {
    ratios.iter().map(|&r| if r > tau2 { 1.0 } else { 0.0 }).collect()
}

/// Sorted random indices `< n`: `max` of them without replacement, or all where `n <= max`.
fn random_subset(n: usize, max: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    let mut ids = rand::seq::index::sample(rng, n, max).into_vec();
    ids.sort_unstable();
    ids
}

fn to_u32(ids: &[usize]) -> Result<Vec<u32>> {
    ids.iter()
        .map(|&i| {
            u32::try_from(i).map_err(|_| Error::InvalidInput {
                what: "points",
                reason: format!("index {i} exceeds u32::MAX"),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    /// Four source points with one-hot descriptors; the target is the source moved by
    /// `t = (1, 0, 0)` with descriptors built so that the matches are known:
    /// - src 0 ↔ tgt 0: mutual, correct (inlier);
    /// - src 1 ↔ tgt 1: mutual, but tgt 1 lies 0.5 m from T·src 1 (outlier);
    /// - src 2 → tgt 2 but tgt 2 → src 3 (not mutual); src 3 → tgt 2, mutual, tgt 2 lies at
    ///   T·src 2, 1 m away from T·src 3 (outlier).
    ///
    /// So 3 mutual matches, 1 inlier, ratio 1/3.
    #[test]
    fn counts_mutual_matches_and_inliers_on_a_constructed_case() {
        let src = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, 2.0),
        ];
        let t = Isometry3::translation(1.0, 0.0, 0.0);
        let tgt = [
            t * src[0],
            t * src[1] + Vector3::new(0.0, 0.5, 0.0),
            t * src[2],
            Point3::new(9.0, 9.0, 9.0),
        ];
        let src_d =
            Descriptors::new(3, vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.8, 0.0, 0.0, 1.0])
                .unwrap();
        // tgt 2 = (0, 0, 1): src 3 (distance 0) beats src 2 (distance 0.2); tgt 3 is far from
        // everything.
        let tgt_d =
            Descriptors::new(3, vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 5.0, 5.0, 5.0])
                .unwrap();
        let config = FmrConfig { num_points: 5000, inlier_threshold_m: 0.1, seed: 0 };
        let s = pair_match_stats(&src, &src_d, &tgt, &tgt_d, &t, &config).unwrap();
        assert_eq!((s.matches, s.inliers), (3, 1));
        assert!((s.inlier_ratio - 1.0 / 3.0).abs() < 1e-15);
        // With τ1 = 0.6 m the 0.5 m match is an inlier too, the 1 m one is not.
        let loose = FmrConfig { inlier_threshold_m: 0.6, ..config };
        let s = pair_match_stats(&src, &src_d, &tgt, &tgt_d, &t, &loose).unwrap();
        assert_eq!((s.matches, s.inliers), (3, 2));
    }

    #[test]
    fn subsets_are_seeded_and_of_the_requested_size() {
        // 50 points on a line with descriptors equal to their coordinate; identity ground
        // truth: with all points every match is a mutual inlier.
        let pts: Vec<_> = (0..50).map(|i| Point3::new(f64::from(i), 0.0, 0.0)).collect();
        let d = Descriptors::new(1, (0..50).map(|i| i as f32).collect()).unwrap();
        let all = FmrConfig { num_points: 5000, inlier_threshold_m: 0.1, seed: 1 };
        let id = Isometry3::identity();
        let s = pair_match_stats(&pts, &d, &pts, &d, &id, &all).unwrap();
        assert_eq!((s.matches, s.inliers), (50, 50));
        let few = FmrConfig { num_points: 20, ..all };
        let s1 = pair_match_stats(&pts, &d, &pts, &d, &id, &few).unwrap();
        assert!(s1.matches <= 20);
        assert_eq!(s1, pair_match_stats(&pts, &d, &pts, &d, &id, &few).unwrap());
    }

    #[test]
    fn recall_is_the_fraction_strictly_above_tau2() {
        let ratios = [0.0, 0.05, 0.051, 0.5];
        assert!((feature_match_recall(&ratios, 0.05).unwrap() - 0.5).abs() < 1e-15);
        let curve = feature_match_recall_curve(&ratios, &[-1.0, 0.05, 0.2, 1.0]).unwrap();
        assert_eq!(curve, vec![1.0, 0.5, 0.25, 0.0]);
        assert_eq!(recalled_flags(&ratios, 0.05), vec![0.0, 0.0, 1.0, 1.0]);
        assert!(feature_match_recall(&[], 0.05).is_err());
        assert!(feature_match_recall(&ratios, f64::NAN).is_err());
    }

    #[test]
    fn rejects_mismatched_and_empty_input() {
        let p = [Point3::origin()];
        let d = Descriptors::new(2, vec![0.0, 0.0]).unwrap();
        let d2 = Descriptors::new(2, vec![0.0; 4]).unwrap();
        let c = FmrConfig::paper(0);
        let id = Isometry3::identity();
        assert!(pair_match_stats(&p, &d2, &p, &d, &id, &c).is_err());
        assert!(
            pair_match_stats(&[], &Descriptors::new(2, vec![]).unwrap(), &p, &d, &id, &c).is_err()
        );
        let d3 = Descriptors::new(3, vec![0.0; 3]).unwrap();
        assert!(pair_match_stats(&p, &d, &p, &d3, &id, &c).is_err());
        let bad = FmrConfig { inlier_threshold_m: 0.0, ..c };
        assert!(pair_match_stats(&p, &d, &p, &d, &id, &bad).is_err());
    }
}
