//! Integration tests of `msreg-robust`, one binary for the whole crate:
//!
//! - [`estimators`]: the conformance suite (`msreg_robust::testkit::conformance`, exported
//!   for estimators of other crates) called for RANSAC, TEASER, SC²-PCR and FGR, with the
//!   table of outlier ratios each is expected to survive;
//! - [`teaser_acceptance`]: the TEASER acceptance runs (1000 at 95 %, 5000 at 99 %);
//! - [`teaser_real_cases`]: TEASER++'s six benchmark cases against their reference R, t, s;
//! - [`timing`]: TEASER's timing table (printed; a reduced table unless `RUN_SLOW_TESTS=1`).
//!
//! The suite lives here rather than in an in-crate `#[cfg(test)]` module so that it sees
//! the crate exactly as a user does (public API only); `testkit` reaches it through the
//! crate's dev-dependency on itself with the `testkit` feature.
//!
//! [`RobustEstimator`]: msreg_geometry::ports::RobustEstimator

// Helpers outside `#[test]` functions are test code too: a panic there is a test failure, and
// the tables they print are the point of some tests.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stdout,
    clippy::print_stderr,
    unreachable_pub,
    reason = "test binary: panics fail the test, printed tables are wanted output"
)]

mod estimators;
mod teaser_acceptance;
mod teaser_real_cases;
mod timing;
