//! Feature-match quality of a network on pairs with known correspondences: the validation
//! signal of training (the full benchmark protocol lives in `msreg-bench`).

use std::collections::HashMap;

use msreg_geometry::matcher::{MatcherConfig, MutualMatcher};
use msreg_geometry::ports::{DescriptorExtractor, FeatureMatcher as _, TrainingPair};

use crate::error::{Error, Result};
use crate::extractor::MsSvConvExtractor;

/// Parameters of the feature-match test (SPEC §4.1 values by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchTest {
    /// A match is an inlier when its points are closer than this, metres (τ1 = 0.1 m).
    pub tau1_m: f64,
    /// A pair is recalled when its inlier ratio exceeds this (τ2 = 0.05).
    pub tau2: f64,
    /// Points sampled per cloud (5000).
    pub max_points: usize,
    /// Seed of the samples.
    pub seed: u64,
}

impl Default for MatchTest {
    fn default() -> Self {
        Self { tau1_m: 0.1, tau2: 0.05, max_points: 5000, seed: 0 }
    }
}

/// Results on a set of pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationReport {
    /// Fraction of pairs whose inlier ratio exceeds τ2.
    pub feature_match_recall: f64,
    /// Mean over pairs of the inlier ratio.
    pub mean_inlier_ratio: f64,
    /// Inlier ratio of every pair, in order.
    pub inlier_ratios: Vec<f64>,
}

/// The inlier ratio of mutual nearest-neighbour matches between the pair's descriptors.
///
/// With a pose, a source point `p` matched to `q` is an inlier when `‖T·p − q‖ < τ1`, over a
/// random sample of each cloud. Without one (UDGE pairs), only source points with a known
/// positive are sampled and `q` must lie within τ1 of that positive's target point.
///
/// Any extractor whose errors convert into ours will do: the trainer validates with
/// [`MsSvConvExtractor`], a test may bring descriptors computed otherwise.
///
/// # Errors
/// [`Error::Training`] for a pair without pose and without positives; descriptor errors.
pub fn inlier_ratio<E>(extractor: &E, pair: &TrainingPair, test: &MatchTest) -> Result<f64>
where
    E: DescriptorExtractor,
    Error: From<E::Error>,
{
    let d_src = extractor.describe(&pair.src)?;
    let d_tgt = extractor.describe(&pair.tgt)?;
    let partner: HashMap<u32, u32> = pair.positives.iter().rev().map(|c| (c.src, c.tgt)).collect();
    let candidates: Vec<u32> = match pair.t_tgt_from_src {
        Some(_) => (0..pair.src.len() as u32).collect(),
        None if partner.is_empty() => {
            return Err(Error::Training(
                "a validation pair with neither pose nor positives".into(),
            ));
        }
        None => {
            let mut c: Vec<u32> = partner.keys().copied().collect();
            c.sort_unstable();
            c
        }
    };
    let matcher = MutualMatcher::new(MatcherConfig {
        max_points: Some(test.max_points),
        mutual: true,
        seed: test.seed,
    });
    let matches = matcher.match_features(&d_src.select(&candidates)?, &d_tgt)?;
    if matches.is_empty() {
        return Ok(0.0);
    }
    let tgt = pair.tgt.positions();
    let inliers = matches
        .iter()
        .filter(|m| {
            let s = candidates[m.src as usize];
            let q = tgt[m.tgt as usize].cast::<f64>();
            let expected = match &pair.t_tgt_from_src {
                Some(t) => t * pair.src.position_f64(s as usize),
                None => tgt[partner[&s] as usize].cast::<f64>(),
            };
            (q - expected).norm() < test.tau1_m
        })
        .count();
    Ok(inliers as f64 / matches.len() as f64)
}

/// [`inlier_ratio`] over `pairs`, summarised.
///
/// # Errors
/// [`Error::Training`] for no pair; those of [`inlier_ratio`].
pub fn validate(
    extractor: &MsSvConvExtractor,
    pairs: &[TrainingPair],
    test: &MatchTest,
) -> Result<ValidationReport> {
    if pairs.is_empty() {
        return Err(Error::Training("no validation pair".into()));
    }
    let inlier_ratios =
        pairs.iter().map(|p| inlier_ratio(extractor, p, test)).collect::<Result<Vec<_>>>()?;
    let n = inlier_ratios.len() as f64;
    Ok(ValidationReport {
        feature_match_recall: inlier_ratios.iter().filter(|&&r| r > test.tau2).count() as f64 / n,
        mean_inlier_ratio: inlier_ratios.iter().sum::<f64>() / n,
        inlier_ratios,
    })
}
