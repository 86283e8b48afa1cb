//! The translation stage (SPEC §5 step 6): component-wise scalar TLS (adaptive voting) over
//! `v_k = dst_k − s·R·src_k`.

use nalgebra::Vector3;

use super::tls::scalar_tls;

/// What [`tls_translation`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct TranslationEstimate {
    /// The translation.
    pub translation: Vector3<f64>,
    /// `inliers[k]`: whether `v_k` is within the range of the estimate on all three axes.
    pub inliers: Vec<bool>,
}

/// Scalar TLS on each axis of `residuals` (`v_k`), every range `range_m = β₀·√cbar2`; a
/// measurement is an inlier iff it is one on every axis. `None` for no measurement.
pub fn tls_translation(residuals: &[Vector3<f64>], range_m: f64) -> Option<TranslationEstimate> {
    let ranges = vec![range_m; residuals.len()];
    let mut translation = Vector3::zeros();
    let mut inliers = vec![true; residuals.len()];
    for axis in 0..3 {
        let values: Vec<f64> = residuals.iter().map(|v| v[axis]).collect();
        let tls = scalar_tls(&values, &ranges)?;
        translation[axis] = tls.estimate;
        for (all, axis_inlier) in inliers.iter_mut().zip(tls.inliers) {
            *all &= axis_inlier;
        }
    }
    Some(TranslationEstimate { translation, inliers })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_axis_must_agree() {
        let t = Vector3::new(1.0, -2.0, 0.5);
        let mut v: Vec<Vector3<f64>> =
            (0..20).map(|k| t + Vector3::new(0.001, -0.002, 0.0) * (k % 3) as f64).collect();
        v[4].y += 3.0;
        v[9] = Vector3::new(10.0, 10.0, 10.0);
        let est = tls_translation(&v, 0.05).unwrap();
        assert!((est.translation - t).norm() < 0.005);
        let outliers: Vec<usize> = (0..20).filter(|&k| !est.inliers[k]).collect();
        assert_eq!(outliers, [4, 9]);
        assert!(tls_translation(&[], 0.1).is_none());
    }
}
