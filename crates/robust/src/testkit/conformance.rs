//! The conformance suite of a [`RobustEstimator`]: one function per property, each taking a
//! constructor `make(seed) -> E` so that seeded estimators get a seed per problem, and
//! [`conformance_tests!`](crate::conformance_tests) to turn them into `#[test]`s in any
//! crate (docs/estimators.md). Every property panics with the estimator's name and the seed
//! when it does not hold.
//!
//! Every problem is a seeded [`synthetic_matches`] cube (3 m side, uniformly random rotation,
//! translation up to 1 m per axis; outliers are uniform points of the moved cube). A run
//! *succeeds* when the estimate is valid with a rotation error below 2° and a translation
//! error below 5 cm.

use super::{SyntheticMatches, SyntheticMatchesConfig, synthetic_matches};
use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator};
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use nalgebra::{Isometry3, Point3};

/// Success thresholds of the outlier sweep.
pub const SUCCESS_ROTATION_DEG: f64 = 2.0;
/// Success thresholds of the outlier sweep.
pub const SUCCESS_TRANSLATION_M: f64 = 0.05;

/// Correspondences of the outlier sweep (99 % outliers leaves 10 inliers).
pub const SWEEP_CORRESPONDENCES: usize = 1000;

/// Seeds of every multi-seed property.
pub const SEEDS: [u64; 3] = [1, 2, 3];

/// Whether an outlier ratio is expected to be survived (every seed succeeds) or not (at
/// least one seed fails: the documented limit of the method).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Every seed succeeds.
    Survives,
    /// At least one seed fails.
    Fails,
}

/// The sweep's outlier ratios, in the order of an expected-survival row.
pub const OUTLIER_RATIOS: [f64; 5] = [0.5, 0.8, 0.9, 0.95, 0.99];

/// Pairs each of [`OUTLIER_RATIOS`] with its expectation.
pub fn survival_table(expected: [Expect; 5]) -> Vec<(f64, Expect)> {
    OUTLIER_RATIOS.into_iter().zip(expected).collect()
}

fn problem(n: usize, outlier_ratio: f64, noise_sigma_m: f64, seed: u64) -> SyntheticMatches {
    synthetic_matches(&SyntheticMatchesConfig {
        noise_sigma_m,
        ..SyntheticMatchesConfig::cube(n, outlier_ratio, seed)
    })
    .unwrap_or_else(|e| panic!("synthetic problem (n {n}, outliers {outlier_ratio}): {e}"))
}

fn errors(est: &Estimate, truth: &Isometry3<f64>) -> (f64, f64) {
    (
        rotation_error_deg(&est.t_tgt_from_src, truth),
        translation_error_m(&est.t_tgt_from_src, truth),
    )
}

fn run<E: RobustEstimator>(estimator: &E, matches: &MatchedPoints) -> Estimate {
    estimator
        .estimate(matches)
        .unwrap_or_else(|e| panic!("{}: unexpected error {e}", estimator.name()))
}

fn check_stages(est: &Estimate, name: &str) {
    assert!(!est.stages.is_empty(), "{name}: no stage");
    assert_eq!(est.stages.last().map(|s| &s.inliers), Some(&est.inliers), "{name}");
    assert!(est.inliers.windows(2).all(|w| w[0] < w[1]), "{name}: inliers not ascending");
}

/// No noise, no outliers: the motion is recovered to 1e-6° and 1e-6 m.
pub fn exact_recovery<E: RobustEstimator>(make: impl Fn(u64) -> E) {
    for seed in SEEDS {
        let p = problem(200, 0.0, 0.0, seed);
        let estimator = make(seed);
        let est = run(&estimator, &p.matches);
        let (rot, trans) = errors(&est, &p.t_tgt_from_src);
        let name = estimator.name();
        assert!(est.valid, "{name}, seed {seed}");
        assert!(rot < 1e-6 && trans < 1e-6, "{name}, seed {seed}: {rot:e}°, {trans:e} m");
        assert_eq!(est.inliers.len(), 200, "{name}, seed {seed}");
        check_stages(&est, name);
    }
}

/// σ = 1 cm on every target, no outliers: within 0.5° and 1 cm.
pub fn noise_1cm<E: RobustEstimator>(make: impl Fn(u64) -> E) {
    for seed in SEEDS {
        let p = problem(200, 0.0, 0.01, seed);
        let estimator = make(seed);
        let est = run(&estimator, &p.matches);
        let (rot, trans) = errors(&est, &p.t_tgt_from_src);
        let name = estimator.name();
        assert!(est.valid, "{name}, seed {seed}");
        assert!(rot < 0.5 && trans < 0.01, "{name}, seed {seed}: {rot}°, {trans} m");
        // With a 5 cm (or wider) inlier bound, at least 90 % of the noisy inliers are kept.
        assert!(est.inliers.len() >= 180, "{name}, seed {seed}: {}", est.inliers.len());
        check_stages(&est, name);
    }
}

/// The outlier sweep ([`SWEEP_CORRESPONDENCES`] matches, σ = 1 cm): at each ratio every
/// seed succeeds ([`Expect::Survives`]) or at least one fails ([`Expect::Fails`]). Runs every
/// ratio before asserting, so one failure reports the whole row.
pub fn outliers<E: RobustEstimator>(make: impl Fn(u64) -> E, table: &[(f64, Expect)]) {
    let name = make(0).name().to_string();
    let mut wrong = Vec::new();
    for &(ratio, expect) in table {
        let mut results = Vec::new();
        for seed in SEEDS {
            let p = problem(SWEEP_CORRESPONDENCES, ratio, 0.01, seed);
            let estimator = make(seed);
            let est = run(&estimator, &p.matches);
            check_stages(&est, &name);
            let (rot, trans) = errors(&est, &p.t_tgt_from_src);
            results.push((rot, trans, est.valid));
        }
        let survived = results.iter().all(|&(rot, trans, valid)| {
            valid && rot < SUCCESS_ROTATION_DEG && trans < SUCCESS_TRANSLATION_M
        });
        println!(
            "{name} at {:.0} % outliers: {} (°, m, valid per seed: {results:.3?})",
            ratio * 100.0,
            if survived { "survives" } else { "fails" }
        );
        if survived != (expect == Expect::Survives) {
            wrong.push((ratio, expect, results));
        }
    }
    assert!(wrong.is_empty(), "{name}: the expected-survival table is wrong at {wrong:?}");
}

/// Swapping source and target gives the inverse transform (within 0.5° and 1 cm), on a
/// problem with `outlier_ratio` outliers.
pub fn swapped_is_inverse<E: RobustEstimator>(make: impl Fn(u64) -> E, outlier_ratio: f64) {
    for seed in SEEDS {
        let p = problem(500, outlier_ratio, 0.01, seed);
        let estimator = make(seed);
        let forward = run(&estimator, &p.matches);
        let backward = run(&estimator, &p.matches.swapped());
        let name = estimator.name();
        assert!(forward.valid && backward.valid, "{name}, seed {seed}");
        let inverse = backward.t_tgt_from_src.inverse();
        let rot = rotation_error_deg(&forward.t_tgt_from_src, &inverse);
        let trans = translation_error_m(&forward.t_tgt_from_src, &inverse);
        assert!(rot < 0.5 && trans < 0.01, "{name}, seed {seed}: {rot}°, {trans} m");
    }
}

/// Collinear points, coincident points, two and zero correspondences: an error or an
/// invalid estimate, never a panic or a valid transform.
pub fn degenerate_inputs<E: RobustEstimator>(make: impl Fn(u64) -> E) {
    let estimator = make(0);
    let name = estimator.name();
    let p = |x: f64| Point3::new(x, 2.0 * x + 1.0, -x);
    let line: Vec<_> = (0..50).map(|i| p(0.1 * i as f64)).collect();
    let moved: Vec<_> = line.iter().map(|q| Point3::new(q.y, -q.x, q.z + 0.3)).collect();
    let cases = [
        ("collinear", MatchedPoints::new(line.clone(), moved)),
        ("collinear, identical", MatchedPoints::new(line.clone(), line)),
        ("duplicates", MatchedPoints::new(vec![p(1.0); 50], vec![p(2.0); 50])),
        ("two", MatchedPoints::new(vec![p(0.0), p(1.0)], vec![p(0.0), p(1.0)])),
        ("none", Ok(MatchedPoints::default())),
    ];
    for (case, matches) in cases {
        let matches = matches.unwrap_or_else(|e| panic!("{case}: {e}"));
        if let Ok(est) = estimator.estimate(&matches) {
            assert!(!est.valid, "{name}: {case} gave a valid estimate");
        }
    }
}

/// `hypotheses(matches, k)` offers at least one and at most `k` candidates, the first being
/// [`RobustEstimator::estimate`]'s, on a problem with `outlier_ratio` outliers.
pub fn hypotheses_start_with_the_estimate<E: RobustEstimator>(
    make: impl Fn(u64) -> E,
    outlier_ratio: f64,
) {
    for seed in SEEDS {
        let p = problem(500, outlier_ratio, 0.01, seed);
        let estimator = make(seed);
        let name = estimator.name();
        let best = run(&estimator, &p.matches);
        for k in [1, 5] {
            let offered = estimator
                .hypotheses(&p.matches, k)
                .unwrap_or_else(|e| panic!("{name}, seed {seed}: unexpected error {e}"));
            assert!(
                (1..=k).contains(&offered.len()),
                "{name}, seed {seed}: {} for k {k}",
                offered.len()
            );
            assert_eq!(offered[0], best, "{name}, seed {seed}: the first is not the estimate");
        }
    }
}

/// The same seed gives the same estimate, twice and on one or two threads.
pub fn deterministic<E: RobustEstimator + Sync>(make: impl Fn(u64) -> E, outlier_ratio: f64) {
    let in_pool = |threads: usize, estimator: &E, matches: &MatchedPoints| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap_or_else(|e| panic!("a rayon pool of {threads}: {e}"))
            .install(|| run(estimator, matches))
    };
    for seed in SEEDS {
        let p = problem(800, outlier_ratio, 0.01, seed);
        let estimator = make(seed);
        let first = run(&estimator, &p.matches);
        let again = run(&make(seed), &p.matches);
        let one = in_pool(1, &estimator, &p.matches);
        let two = in_pool(2, &estimator, &p.matches);
        let name = estimator.name();
        assert_eq!(first, again, "{name}, seed {seed}");
        assert_eq!(first, one, "{name}, seed {seed}: 1 thread");
        assert_eq!(first, two, "{name}, seed {seed}: 2 threads");
    }
}

/// Every property of the suite as `#[test]` functions, for the estimator `make(seed)`
/// builds; call it inside a test module of the estimator's crate:
///
/// ```
/// mod my_estimator {
///     use msreg_robust::testkit::conformance::Expect::{Fails, Survives};
///     use msreg_robust::{Ransac, RansacConfig};
///     msreg_robust::conformance_tests! {
///         make: |seed| Ransac::new(RansacConfig { seed, ..RansacConfig::open3d(0.05) }).unwrap(),
///         // at 50, 80, 90, 95, 99 % outliers (1000 matches, σ = 1 cm)
///         survives: [Survives, Survives, Survives, Survives, Fails],
///         swapped_outliers: 0.8,       // the outlier ratio of the swapped-input check
///         deterministic_outliers: 0.9, // and of the determinism check
///     }
/// }
/// ```
///
/// (Here with our RANSAC; `crates/estimator-example/tests/conformance.rs` does it for an
/// estimator of another crate.) The crate's dev-dependencies need `msreg-robust` with the
/// `testkit` feature, nothing else (the suite brings its own thread pools).
#[macro_export]
macro_rules! conformance_tests {
    (
        make: $make:expr,
        survives: $expected:expr,
        swapped_outliers: $swapped:expr,
        deterministic_outliers: $deterministic:expr $(,)?
    ) => {
        #[test]
        fn conformance_exact_recovery() {
            $crate::testkit::conformance::exact_recovery($make);
        }
        #[test]
        fn conformance_noise_1cm() {
            $crate::testkit::conformance::noise_1cm($make);
        }
        #[test]
        fn conformance_outlier_sweep() {
            $crate::testkit::conformance::outliers(
                $make,
                &$crate::testkit::conformance::survival_table($expected),
            );
        }
        #[test]
        fn conformance_swapped_is_inverse() {
            $crate::testkit::conformance::swapped_is_inverse($make, $swapped);
        }
        #[test]
        fn conformance_degenerate_inputs() {
            $crate::testkit::conformance::degenerate_inputs($make);
        }
        #[test]
        fn conformance_hypotheses() {
            $crate::testkit::conformance::hypotheses_start_with_the_estimate($make, $swapped);
        }
        #[test]
        fn conformance_deterministic() {
            $crate::testkit::conformance::deterministic($make, $deterministic);
        }
    };
}
