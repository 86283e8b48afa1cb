//! The acceptance runs for TEASER: σ = 1 cm, noise bound 5 cm, 3 m cube, paper
//! settings otherwise; success is a valid estimate with a rotation error below 2°.
//!
//! - 1000 correspondences at 95 % outliers: every one of 20 seeds;
//! - 5000 correspondences at 99 % outliers (50 inliers): 3 seeds, 10 with
//!   `RUN_SLOW_TESTS=1`.

use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_robust::testkit::{SyntheticMatchesConfig, synthetic_matches};
use msreg_robust::{Teaser, TeaserConfig};

fn solves_every_seed(n: usize, ratio: f64, seeds: std::ops::Range<u64>) {
    let teaser = Teaser::new(TeaserConfig {
        noise_bound_m: 0.05,
        max_clique_time_limit_s: 60.0,
        ..TeaserConfig::paper_3dmatch()
    })
    .unwrap();
    for seed in seeds {
        let p = synthetic_matches(&SyntheticMatchesConfig::cube(n, ratio, seed)).unwrap();
        let outcome = teaser.run(&p.matches).unwrap();
        let t = &outcome.estimate.t_tgt_from_src;
        let rot = rotation_error_deg(t, &p.t_tgt_from_src);
        let trans = translation_error_m(t, &p.t_tgt_from_src);
        let clique = outcome.estimate.stages[0].inliers.len();
        println!(
            "N {n}, {ratio} outliers, seed {seed}: {rot:.3}°, {:.2} cm, clique {clique} / {} \
             inliers, {:.1} ms",
            trans * 100.0,
            p.inliers.len(),
            outcome.timings.total.as_secs_f64() * 1e3
        );
        assert!(outcome.estimate.valid && rot < 2.0, "N {n}, {ratio}, seed {seed}: {rot}°");
        assert!(outcome.clique_proven_maximum);
    }
}

#[test]
fn solves_1000_at_95_percent_outliers_on_every_seed() {
    solves_every_seed(1000, 0.95, 0..20);
}

#[test]
fn solves_5000_at_99_percent_outliers() {
    let slow = std::env::var("RUN_SLOW_TESTS").is_ok_and(|v| v == "1");
    solves_every_seed(5000, 0.99, 0..if slow { 10 } else { 3 });
}
