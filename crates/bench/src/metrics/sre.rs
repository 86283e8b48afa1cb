//! Scaled registration error (Fontana et al.; ../shared/SPEC.md §4.1 step 8) and the median
//! over pairs.
//!
//! The reference formula (PCRB `metric/metric.py`, `metric.hpp`) is
//! `mean_i ‖c1_i − c2_i‖ / ‖c1_i − centroid(c1)‖`, with `c1` the first argument. Here
//! `c1 = A = T_est X` and `c2 = B = T_gt X`, the sampled source points under the estimate and
//! under the ground truth, so the centroid is that of the **estimated** cloud `A`, as TP3D
//! does. For a rigid `T_est` the choice does not change the value:
//! `‖A_i − centroid(A)‖ = ‖X_i − centroid(X)‖` whichever cloud is used; what matters is
//! precision, hence f64 throughout (PCRB warns about large coordinates). A point at the
//! centroid would divide by zero: the denominator is `‖A_i − c‖ + 1e-12`, TP3D's guard.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{Error, Result};

/// Added to each denominator `‖A_i − centroid(A)‖` (TP3D's guard against a point at the
/// centroid).
pub const SRE_DENOMINATOR_GUARD: f64 = 1e-12;

/// Scaled registration error of `t_est` against `t_gt` on the points `x`:
/// `(1/|X|) Σ_i ‖A_i − B_i‖ / (‖A_i − c‖ + 1e-12)` with `A = t_est x`, `B = t_gt x`,
/// `c = mean(A)`.
///
/// # Errors
/// [`Error::InvalidInput`] if `x` is empty or a coordinate is not finite.
pub fn scaled_registration_error(
    x: &[Point3<f64>],
    t_est: &Isometry3<f64>,
    t_gt: &Isometry3<f64>,
) -> Result<f64> {
    if x.is_empty() {
        return Err(Error::InvalidInput { what: "points", reason: "no point".into() });
    }
    if let Some(i) = x.iter().position(|p| !p.coords.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidInput {
            what: "points",
            reason: format!("point {i} has a non-finite coordinate"),
        });
    }
    let a: Vec<Point3<f64>> = x.iter().map(|p| t_est * p).collect();
    let n = a.len() as f64;
    let c = a.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let sum: f64 = a
        .iter()
        .zip(x)
        .map(|(a_i, x_i)| {
            let b_i = t_gt * x_i;
            (a_i - b_i).norm() / ((a_i.coords - c).norm() + SRE_DENOMINATOR_GUARD)
        })
        .sum();
    Ok(sum / n)
}

/// Median of `values` (the mean of the two middle values for an even count, as numpy does).
///
/// # Errors
/// [`Error::InvalidInput`] if `values` is empty or holds a NaN.
pub fn median(values: &[f64]) -> Result<f64> {
    if values.is_empty() {
        return Err(Error::InvalidInput { what: "values", reason: "no value".into() });
    }
    if values.iter().any(|v| v.is_nan()) {
        return Err(Error::InvalidInput { what: "values", reason: "NaN value".into() });
    }
    let mut sorted = values.to_vec();
    sorted.sort_unstable_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Ok(if sorted.len().is_multiple_of(2) {
        0.5 * (sorted[mid - 1] + sorted[mid])
    } else {
        sorted[mid]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_points_by_hand() {
        // X = (2,0,0), (−2,0,0), (0,1,0), (0,−1,0); T_gt = I; T_est = translation (0.3, 0, 0.4).
        // A = X + (0.3, 0, 0.4), B = X, so ‖A_i − B_i‖ = √(0.09 + 0.16) = 0.5 for every i.
        // centroid(A) = (0.3, 0, 0.4), so ‖A_i − c‖ = ‖X_i‖ = 2, 2, 1, 1.
        // SRE = (0.5/2 + 0.5/2 + 0.5/1 + 0.5/1) / 4 = (0.25 + 0.25 + 0.5 + 0.5) / 4 = 0.375.
        let x = [
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(-2.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
        ];
        let est = Isometry3::translation(0.3, 0.0, 0.4);
        let sre = scaled_registration_error(&x, &est, &Isometry3::identity()).unwrap();
        assert!((sre - 0.375).abs() < 1e-12, "{sre}");
        assert!(scaled_registration_error(&x, &est, &est).unwrap().abs() < 1e-15);
    }

    #[test]
    fn is_invariant_to_a_common_rigid_motion_and_exact_at_large_coordinates() {
        // The same 4-point case carried 1e6 m away and rotated: still 0.375 in f64.
        let x = [
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(-2.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
        ];
        let far = Isometry3::new(Vector3::new(1e6, -2e6, 3e5), Vector3::new(0.4, -0.1, 1.2));
        let gt = far;
        let est = far * Isometry3::translation(0.3, 0.0, 0.4);
        let sre = scaled_registration_error(&x, &est, &gt).unwrap();
        assert!((sre - 0.375).abs() < 1e-9, "{sre}");
    }

    #[test]
    fn median_and_errors() {
        assert_eq!(median(&[3.0, 1.0, 2.0]).unwrap(), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]).unwrap(), 2.5);
        assert!(median(&[]).is_err());
        assert!(median(&[1.0, f64::NAN]).is_err());
        assert!(
            scaled_registration_error(&[], &Isometry3::identity(), &Isometry3::identity()).is_err()
        );
        let nan = [Point3::new(f64::NAN, 0.0, 0.0)];
        assert!(
            scaled_registration_error(&nan, &Isometry3::identity(), &Isometry3::identity())
                .is_err()
        );
    }
}
