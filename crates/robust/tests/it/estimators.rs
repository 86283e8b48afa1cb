//! The conformance properties called for every estimator of the crate.
//!
//! ## Expected survival (1000 matches, σ = 1 cm, 3 seeds, success = valid, < 2°, < 5 cm)
//!
//! | outliers | RANSAC | TEASER | FGR |
//! |---|---|---|---|
//! | 50 % | survives | survives | survives |
//! | 80 % | survives | survives | survives |
//! | 90 % | survives | survives | survives |
//! | 95 % | survives | survives | fails (1 of 3 seeds: 92°) |
//! | 99 % | fails (2 of 3 seeds) | survives | fails (3 of 3) |
//!
//! - RANSAC (Open3D settings with both checkers, 5 cm, 100k iterations): at 99 % an
//!   all-inlier triple has probability 1e-6 per draw, beyond 100k iterations.
//! - TEASER (paper settings with a 5 cm noise bound): the ten inliers of the 99 % case
//!   still form the largest consistent set.
//! - FGR (TP3D's μ schedule, 1 m² → 0.125 m², from the identity): a local method, and these
//!   outliers are its easy case: uniform over the *moved* cube, they are spread evenly
//!   around the true target and pull the first, unweighted least-squares step towards the
//!   truth's centroid rather than away from it. From 95 % on, the inliers no longer
//!   outweigh them in that first step and some seeds land in a wrong basin. Real matches
//!   (clustered, structured outliers) are harder for FGR than this sweep.
//!
//! A new estimator adds one `mod` below calling every property with its own row.

use msreg_robust::{Fgr, FgrConfig, Ransac, RansacConfig, Sc2, Sc2Config, Teaser, TeaserConfig};

use crate::conformance::{
    Expect, degenerate_inputs, deterministic, exact_recovery, noise_1cm, outliers,
    swapped_is_inverse,
};

/// The sweep's outlier ratios.
const RATIOS: [f64; 5] = [0.5, 0.8, 0.9, 0.95, 0.99];

fn table(expected: [Expect; 5]) -> Vec<(f64, Expect)> {
    RATIOS.into_iter().zip(expected).collect()
}

fn ransac(seed: u64) -> Ransac {
    Ransac::new(RansacConfig {
        edge_length_ratio: Some(0.9),
        distance_check_m: Some(0.05),
        seed,
        ..RansacConfig::open3d(0.05)
    })
    .unwrap()
}

fn teaser(_seed: u64) -> Teaser {
    Teaser::new(TeaserConfig {
        noise_bound_m: 0.05,
        max_clique_time_limit_s: 30.0,
        ..TeaserConfig::paper_3dmatch()
    })
    .unwrap()
}

fn sc2(_seed: u64) -> Sc2 {
    Sc2::new(Sc2Config {
        compatibility_m: 0.05,
        inlier_distance_m: 0.05,
        ..Sc2Config::paper_3dmatch()
    })
    .unwrap()
}

mod sc2 {
    use super::*;
    use crate::conformance::Expect::Survives;

    const EXPECTED: [Expect; 5] = [Survives; 5];

    #[test]
    fn exact() {
        exact_recovery(sc2);
    }
    #[test]
    fn noise() {
        noise_1cm(sc2);
    }
    #[test]
    fn outlier_sweep() {
        outliers(sc2, &table(EXPECTED));
    }
    #[test]
    fn swapped() {
        swapped_is_inverse(sc2, 0.9);
    }
    #[test]
    fn degenerate() {
        degenerate_inputs(sc2);
    }
    #[test]
    fn determinism() {
        deterministic(sc2, 0.9);
    }
}

fn fgr(_seed: u64) -> Fgr {
    Fgr::new(FgrConfig::tp3d()).unwrap()
}

mod ransac {
    use super::*;
    use crate::conformance::Expect::{Fails, Survives};

    const EXPECTED: [Expect; 5] = [Survives, Survives, Survives, Survives, Fails];

    #[test]
    fn exact() {
        exact_recovery(ransac);
    }
    #[test]
    fn noise() {
        noise_1cm(ransac);
    }
    #[test]
    fn outlier_sweep() {
        outliers(ransac, &table(EXPECTED));
    }
    #[test]
    fn swapped() {
        swapped_is_inverse(ransac, 0.8);
    }
    #[test]
    fn degenerate() {
        degenerate_inputs(ransac);
    }
    #[test]
    fn determinism() {
        deterministic(ransac, 0.9);
    }
}

mod teaser {
    use super::*;
    use crate::conformance::Expect::Survives;

    const EXPECTED: [Expect; 5] = [Survives; 5];

    #[test]
    fn exact() {
        exact_recovery(teaser);
    }
    #[test]
    fn noise() {
        noise_1cm(teaser);
    }
    #[test]
    fn outlier_sweep() {
        outliers(teaser, &table(EXPECTED));
    }
    #[test]
    fn swapped() {
        swapped_is_inverse(teaser, 0.9);
    }
    #[test]
    fn degenerate() {
        degenerate_inputs(teaser);
    }
    #[test]
    fn determinism() {
        deterministic(teaser, 0.95);
    }
}

mod fgr {
    use super::*;
    use crate::conformance::Expect::{Fails, Survives};

    const EXPECTED: [Expect; 5] = [Survives, Survives, Survives, Fails, Fails];

    #[test]
    fn exact() {
        exact_recovery(fgr);
    }
    #[test]
    fn noise() {
        noise_1cm(fgr);
    }
    #[test]
    fn outlier_sweep() {
        outliers(fgr, &table(EXPECTED));
    }
    #[test]
    fn swapped() {
        swapped_is_inverse(fgr, 0.0);
    }
    #[test]
    fn degenerate() {
        degenerate_inputs(fgr);
    }
    #[test]
    fn determinism() {
        deterministic(fgr, 0.5);
    }
}
