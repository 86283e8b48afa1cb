//! The exported conformance suite of `msreg-robust`, run on an estimator of another crate.
//!
//! Expected survival (1000 matches, σ = 1 cm, 3 seeds, success = valid, < 2°, < 5 cm): the
//! row below. A single greedy clique starts from the match with the most compatible
//! partners; past the ratio where random outlier pairs outnumber the inliers' partners, that
//! seed is an outlier and the clique a chance one.
#![allow(clippy::unwrap_used, reason = "tests: a panic is a failure")]

use msreg_estimator_example::GreedyClique;
use msreg_robust::testkit::conformance::Expect::{Fails, Survives};

fn greedy(_seed: u64) -> GreedyClique {
    GreedyClique::new(0.05).unwrap()
}

msreg_robust::conformance_tests! {
    make: greedy,
    survives: [Survives, Survives, Survives, Survives, Fails],
    swapped_outliers: 0.8,
    deterministic_outliers: 0.9,
}
