//! TEASER++'s six solver benchmark cases (`shared/data/solver/teaser/benchmark_{1..6}`):
//! column-aligned `src.ply` / `dst.ply` correspondences with a scale, the reference `R`,
//! `t`, `s` and the noise bound in `parameters.txt`.
//!
//! Settings are TEASER++'s `registration-benchmark.cc` ([`TeaserConfig::teaser_benchmark`]:
//! estimated scale, cbar2 1, GNC-TLS 1.4 / 100 / 1e-12), and so are the tolerances it
//! asserts: cases 1–5 (no noise) 1e-5 in scale, in rotation (radians, the angle of
//! `R_refᵀ R`) and in translation (metres, norm); case 6 (σ = 1 cm, 90 % outliers, noise bound
//! 3.4 cm) 1e-2, 1e-2 rad and 2e-2 m. The PLY files store float32 coordinates, as TEASER++
//! reads them too.

use std::path::Path;

use msreg_geometry::MatchedPoints;
use msreg_io::read_cloud;
use msreg_robust::{Teaser, TeaserConfig};
use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};

use msreg_tests::shared_data;

fn numbers(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap()
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect()
}

fn noise_bound(path: &Path) -> f64 {
    let text = std::fs::read_to_string(path).unwrap();
    let line = text.lines().find(|l| l.starts_with("Noise Bound")).unwrap();
    line.split(':').nth(1).unwrap().trim().parse().unwrap()
}

fn points(path: &Path) -> Vec<Point3<f64>> {
    read_cloud(path).unwrap().positions().iter().map(|p| p.cast::<f64>()).collect()
}

#[test]
fn teaser_matches_the_reference_solutions() {
    let Some(data) = shared_data() else { return };
    for case in 1..=6 {
        let dir = data.join(format!("solver/teaser/benchmark_{case}"));
        let matches =
            MatchedPoints::new(points(&dir.join("src.ply")), points(&dir.join("dst.ply"))).unwrap();
        let r_ref = Matrix3::from_row_slice(&numbers(&dir.join("R_ref.csv")));
        let t_ref = Vector3::from_column_slice(&numbers(&dir.join("t_ref.csv")));
        let s_ref = numbers(&dir.join("s_ref.csv"))[0];
        let bound = noise_bound(&dir.join("parameters.txt"));
        let teaser = Teaser::new(TeaserConfig::teaser_benchmark(bound)).unwrap();
        let outcome = teaser.run(&matches).unwrap();
        let est = &outcome.estimate;
        let r_ref = UnitQuaternion::from_matrix(&r_ref);
        let rotation_error_rad = est.t_tgt_from_src.rotation.angle_to(&r_ref);
        let translation_error_m = (est.t_tgt_from_src.translation.vector - t_ref).norm();
        let scale_error = (outcome.scale - s_ref).abs();
        let (s_tol, r_tol, t_tol) = if case == 6 { (1e-2, 1e-2, 2e-2) } else { (1e-5, 1e-5, 1e-5) };
        println!(
            "benchmark_{case}: {} matches, noise bound {bound}: scale error {scale_error:.2e}, \
             rotation error {rotation_error_rad:.2e} rad, translation error \
             {translation_error_m:.2e} m; clique {}, translation inliers {}",
            matches.len(),
            est.stages[0].inliers.len(),
            est.inliers.len()
        );
        assert!(est.valid, "benchmark_{case}: {:?}", outcome.invalid_reason);
        assert!(scale_error <= s_tol, "benchmark_{case}: scale error {scale_error}");
        assert!(rotation_error_rad <= r_tol, "benchmark_{case}: rotation {rotation_error_rad}");
        assert!(
            translation_error_m <= t_tol,
            "benchmark_{case}: translation {translation_error_m}"
        );
    }
}
