//! Choosing among refined hypotheses by free space (issue #22's low-overlap verifier).
//!
//! At 10–20 % overlap a wrong motion often has more support among the matches than the true
//! one (a room turned by a half turn, a slide along a wall): no score of the matches or of
//! the clouds' nearness separates them. What may is what each sensor saw through. Under
//! the true motion, one scan's points rarely lie in the space the other's sensor saw empty;
//! under a wrong one, many do. So each hypothesis's support (matches within a base voxel)
//! is weighed against the fraction of its points in the other sensor's free space, by a
//! [`FreeSpaceRule`]: set aside beyond a threshold, or discounted. This needs each cloud's
//! sensor position ([`crate::Prepared::viewpoint`]); without either, verification keeps its
//! fitness rule.
//!
//! Measured (docs/RESULTS.md, "Low overlap"): on simulated single-view rooms the 5 %
//! threshold registers 1.6× RANSAC at 10–20 % overlap; on the real held-out pairs, and on
//! simulated rooms whose views fuse a moving camera's frames, fewer than the estimator's
//! own first hypothesis, because true motions there put up to a third of the checked
//! points in free space (parts of a fused fragment were seen from elsewhere than its
//! origin; range noise; mixed pixels). [`FreeSpaceRule::Discount`] never sets a hypothesis
//! aside. Both are options, not defaults.

use msreg_geometry::MatchedPoints;
use msreg_geometry::visibility::{FreeSpaceCount, RangeImage};
use nalgebra::Isometry3;

use crate::{PipelineConfig, Prepared, Result};

/// The free-space test's settings, in the units of the base voxel where lengths are
/// concerned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeSpaceConfig {
    /// Range-image pixel at a cube face's centre, degrees, in [0.1, 10].
    pub pixel_deg: f64,
    /// A point is in free space when nearer its sensor than the recorded surface by more
    /// than this many base voxels (range noise, refinement error).
    pub margin_voxels: f64,
    /// How the free-space fraction weighs against support.
    pub rule: FreeSpaceRule,
}

/// How verification weighs a hypothesis's free-space fraction `f` (of its checked points)
/// against its support `m` (matches within a base voxel after refinement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FreeSpaceRule {
    /// Hypotheses with `f` above `max_fraction` are set aside, the most `m` among the rest
    /// wins (none left: the lowest `f`).
    Threshold {
        /// The largest fraction admitted, in [0, 1].
        max_fraction: f64,
    },
    /// The most `m · (1 − f)^power` wins: a hypothesis is discounted, never set aside, so a
    /// truth that some noise puts in free space still beats one that slides the clouds out of
    /// each other's view.
    Discount {
        /// The discount's power, finite and not negative.
        power: f64,
    },
}

impl Default for FreeSpaceConfig {
    /// 1° pixels, a 3-voxel margin and the 5 % threshold: the rule chosen first, on the
    /// single-view validation rooms. The fused-fragment rooms and the held-out pairs
    /// preferred [`FreeSpaceRule::Discount`] with power 10 (docs/RESULTS.md, "Low overlap"),
    /// which callers ask for; the default stays the rule the first measurements name.
    fn default() -> Self {
        Self {
            pixel_deg: 1.0,
            margin_voxels: 3.0,
            rule: FreeSpaceRule::Threshold { max_fraction: 0.05 },
        }
    }
}

/// Both clouds' range images, for the sensors that are known.
pub(crate) struct FreeSpaceCheck {
    src_image: Option<RangeImage>,
    tgt_image: Option<RangeImage>,
    margin_m: f64,
}

impl FreeSpaceCheck {
    /// The range images of the base-grid clouds from their viewpoints; `None` when neither
    /// viewpoint is known.
    ///
    /// # Errors
    /// [`crate::Error::Config`] for settings out of range; the range image's errors.
    pub(crate) fn new(
        src: &Prepared,
        tgt: &Prepared,
        config: &PipelineConfig,
    ) -> Result<Option<Self>> {
        // Settings are checked only where they are used: the fitness rule ignores them.
        if src.viewpoint.is_none() && tgt.viewpoint.is_none() {
            return Ok(None);
        }
        let settings = config.free_space;
        if !(settings.margin_voxels >= 0.0 && settings.margin_voxels.is_finite()) {
            return Err(crate::Error::Config(format!(
                "the free-space margin must be finite and not negative, got {} voxels",
                settings.margin_voxels
            )));
        }
        match settings.rule {
            FreeSpaceRule::Threshold { max_fraction } if !(0.0..=1.0).contains(&max_fraction) => {
                return Err(crate::Error::Config(format!(
                    "the free-space fraction must be in [0, 1], got {max_fraction}"
                )));
            }
            FreeSpaceRule::Discount { power } if !(power >= 0.0 && power.is_finite()) => {
                return Err(crate::Error::Config(format!(
                    "the free-space discount's power must be finite and not negative, got {power}"
                )));
            }
            _ => {}
        }
        if !(0.1..=10.0).contains(&settings.pixel_deg) {
            return Err(crate::Error::Config(format!(
                "the range-image pixel must be in [0.1, 10] degrees, got {}",
                settings.pixel_deg
            )));
        }
        let pixel_rad = settings.pixel_deg.to_radians();
        let image = |cloud: &Prepared| {
            cloud
                .viewpoint
                .map(|v| RangeImage::new(cloud.fine.positions(), v, pixel_rad))
                .transpose()
                .map_err(|e| crate::Error::stage("verify", e))
        };
        let (src_image, tgt_image) = (image(src)?, image(tgt)?);
        let margin_m = settings.margin_voxels * f64::from(config.base_voxel_m);
        Ok(Some(Self { src_image, tgt_image, margin_m }))
    }

    /// The base-grid points each known sensor sees in its free space under
    /// `t_tgt_from_src`: the source's in the target's image, the target's in the source's,
    /// summed.
    pub(crate) fn count(
        &self,
        src: &Prepared,
        tgt: &Prepared,
        t_tgt_from_src: &Isometry3<f64>,
    ) -> FreeSpaceCount {
        let mut total = FreeSpaceCount::default();
        let mut add = |c: FreeSpaceCount| {
            total.seen += c.seen;
            total.in_free_space += c.in_free_space;
            total.on_surface += c.on_surface;
        };
        if let Some(image) = &self.tgt_image {
            add(image.count_in_free_space(src.fine.positions(), t_tgt_from_src, self.margin_m));
        }
        if let Some(image) = &self.src_image {
            let t_src_from_tgt = t_tgt_from_src.inverse();
            add(image.count_in_free_space(tgt.fine.positions(), &t_src_from_tgt, self.margin_m));
        }
        total
    }
}

/// Matches that `t_tgt_from_src` brings closer than `distance_m` (strictly, as feature-match
/// recall's inlier test).
pub fn matches_within(
    matches: &MatchedPoints,
    t_tgt_from_src: &Isometry3<f64>,
    distance_m: f64,
) -> usize {
    let d2 = distance_m * distance_m;
    let src = matches.src().iter();
    src.zip(matches.tgt()).filter(|(s, t)| (t_tgt_from_src * *s - *t).norm_squared() < d2).count()
}

/// What verification knows of one refined hypothesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Evidence {
    /// Matches within one base voxel after refinement.
    pub(crate) matches_within_voxel: usize,
    /// Its free-space count.
    pub(crate) free_space: FreeSpaceCount,
}

/// The position of the hypothesis `rule` chooses (the first on a tie); `None` for no
/// hypothesis.
pub(crate) fn choose(evidence: &[Evidence], rule: FreeSpaceRule) -> Option<usize> {
    let support = |e: &Evidence| e.matches_within_voxel as f64;
    let all = || evidence.iter().enumerate();
    match rule {
        FreeSpaceRule::Threshold { max_fraction } => first_max(
            all()
                .filter(|(_, e)| e.free_space.fraction() <= max_fraction)
                .map(|(i, e)| (i, support(e))),
        )
        .or_else(|| first_max(all().map(|(i, e)| (i, -e.free_space.fraction())))),
        FreeSpaceRule::Discount { power } => first_max(
            all().map(|(i, e)| (i, support(e) * (1.0 - e.free_space.fraction()).powf(power))),
        ),
    }
}

/// The position of the first largest score among `(position, score)` pairs.
pub(crate) fn first_max(scores: impl IntoIterator<Item = (usize, f64)>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, s) in scores {
        if best.is_none_or(|(_, b)| s > b) {
            best = Some((i, s));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn threshold(max_fraction: f64) -> FreeSpaceRule {
        FreeSpaceRule::Threshold { max_fraction }
    }

    fn evidence(matches_within_voxel: usize, seen: usize, in_free_space: usize) -> Evidence {
        Evidence {
            matches_within_voxel,
            free_space: FreeSpaceCount { seen, in_free_space, on_surface: 0 },
        }
    }

    #[test]
    fn the_best_supported_hypothesis_that_respects_free_space_wins() {
        // The second has the most support but puts 30 % of its points in free space.
        let e = [evidence(20, 1000, 10), evidence(40, 1000, 300), evidence(25, 1000, 40)];
        assert_eq!(choose(&e, threshold(0.05)), Some(2));
        // With every hypothesis admitted, support alone decides.
        assert_eq!(choose(&e, threshold(1.0)), Some(1));
        // A tie keeps the estimator's order.
        assert_eq!(choose(&[evidence(5, 10, 0), evidence(5, 10, 0)], threshold(0.05)), Some(0));
    }

    #[test]
    fn when_every_hypothesis_violates_free_space_the_least_violating_wins() {
        let e = [evidence(40, 100, 50), evidence(10, 100, 20), evidence(30, 100, 30)];
        assert_eq!(choose(&e, threshold(0.05)), Some(1));
        assert_eq!(choose(&[], threshold(0.05)), None);
    }

    #[test]
    fn the_discount_weighs_support_against_free_space_without_setting_any_aside() {
        // A truth with 8 % in free space and 34 matches, a slide out of view with 1 match and
        // nothing seen, a wrong fit with 40 matches and 30 % in free space.
        let e = [evidence(1, 0, 0), evidence(34, 1000, 80), evidence(40, 1000, 300)];
        let discount = |power| FreeSpaceRule::Discount { power };
        // 34 · 0.92¹⁰ = 14.8 beats 40 · 0.7¹⁰ = 1.1 and 1 · 1¹⁰.
        assert_eq!(choose(&e, discount(10.0)), Some(1));
        // The threshold sets the truth aside and keeps the slide.
        assert_eq!(choose(&e, threshold(0.05)), Some(0));
        // Power 0: support alone.
        assert_eq!(choose(&e, discount(0.0)), Some(2));
        assert_eq!(choose(&[], discount(10.0)), None);
    }
}
