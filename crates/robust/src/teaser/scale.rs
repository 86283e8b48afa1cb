//! The scale stage (SPEC §5 step 2): known scale, or scalar TLS over the length ratios of
//! all pairwise measurements.

use nalgebra::Point3;
use rayon::prelude::*;

use super::tls::scalar_tls;

/// What [`estimate_scale`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleEstimate {
    /// The estimated scale `s` (`dst ≈ s·R·src + t`).
    pub scale: f64,
    /// Pairwise measurements whose ratio agrees with `s` within its range.
    pub inlier_pairs: usize,
    /// Pairwise measurements that voted (those with a source length above zero).
    pub voting_pairs: usize,
}

/// Scalar TLS over `‖dst_j − dst_i‖ / ‖src_j − src_i‖` for every pair `i < j`, each with the
/// range `2·β₀·√cbar2 / ‖src_j − src_i‖` (`tolerance_m = 2·β₀·√cbar2`). Pairs whose source
/// points coincide carry no scale information and do not vote (TEASER++ would divide by
/// zero). `None` when no pair votes (fewer than two distinct source points).
///
/// Memory: two doubles per pair plus the sweep's events, O(N²).
pub fn estimate_scale(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    tolerance_m: f64,
) -> Option<ScaleEstimate> {
    let n = src.len().min(dst.len());
    let per_row: Vec<Vec<(f64, f64)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            (i + 1..n)
                .filter_map(|j| {
                    let src_len = (src[j] - src[i]).norm();
                    let dst_len = (dst[j] - dst[i]).norm();
                    (src_len > 0.0).then(|| (dst_len / src_len, tolerance_m / src_len))
                })
                .collect()
        })
        .collect();
    let (ratios, ranges): (Vec<f64>, Vec<f64>) = per_row.into_iter().flatten().unzip();
    let tls = scalar_tls(&ratios, &ranges)?;
    Some(ScaleEstimate {
        scale: tls.estimate,
        inlier_pairs: tls.inliers.iter().filter(|&&b| b).count(),
        voting_pairs: ratios.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_scale_despite_outliers() {
        let src: Vec<Point3<f64>> = (0..30)
            .map(|k| {
                let a = k as f64;
                Point3::new(a.sin(), (1.3 * a).cos(), 0.1 * a)
            })
            .collect();
        let mut dst: Vec<Point3<f64>> =
            src.iter().map(|p| Point3::from(p.coords * 2.5 + nalgebra::Vector3::x())).collect();
        for k in [3, 11, 17, 25] {
            dst[k] = Point3::new(k as f64, -1.0, 0.5);
        }
        let est = estimate_scale(&src, &dst, 2e-3).unwrap();
        assert!((est.scale - 2.5).abs() < 1e-6, "{}", est.scale);
        // The 26 inliers' 325 pairs agree; pairs with an outlier almost never do.
        assert!(est.inlier_pairs >= 325 && est.inlier_pairs < 340, "{}", est.inlier_pairs);
        assert_eq!(est.voting_pairs, 435);
        let same = vec![Point3::origin(); 4];
        assert!(estimate_scale(&same, &same, 0.1).is_none());
    }
}
