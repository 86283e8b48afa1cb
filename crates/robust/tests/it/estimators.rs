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
//! A new estimator adds one `mod` below: `conformance_tests!` with its own row
//! (docs/estimators.md).

use msreg_robust::conformance_tests;
use msreg_robust::testkit::conformance::Expect::{Fails, Survives};
use msreg_robust::{
    Fgr, FgrConfig, Mac, MacConfig, Ransac, RansacConfig, Sc2, Sc2Config, Teaser, TeaserConfig,
};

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

fn mac(_seed: u64) -> Mac {
    Mac::new(MacConfig {
        compatibility_m: 0.05,
        inlier_distance_m: 0.05,
        ..MacConfig::paper_3dmatch()
    })
    .unwrap()
}

fn fgr(_seed: u64) -> Fgr {
    Fgr::new(FgrConfig::tp3d()).unwrap()
}

mod ransac {
    use super::*;
    conformance_tests! {
        make: ransac,
        survives: [Survives, Survives, Survives, Survives, Fails],
        swapped_outliers: 0.8,
        deterministic_outliers: 0.9,
    }
}

mod teaser {
    use super::*;
    conformance_tests! {
        make: teaser,
        survives: [Survives; 5],
        swapped_outliers: 0.9,
        deterministic_outliers: 0.95,
    }
}

mod sc2 {
    use super::*;
    conformance_tests! {
        make: sc2,
        survives: [Survives; 5],
        swapped_outliers: 0.9,
        deterministic_outliers: 0.9,
    }
}

mod mac {
    use super::*;
    conformance_tests! {
        make: mac,
        survives: [Survives; 5],
        swapped_outliers: 0.9,
        deterministic_outliers: 0.9,
    }
}

mod fgr {
    use super::*;
    conformance_tests! {
        make: fgr,
        survives: [Survives, Survives, Survives, Fails, Fails],
        swapped_outliers: 0.0,
        deterministic_outliers: 0.5,
    }
}
