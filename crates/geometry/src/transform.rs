//! Rigid transforms and their errors.
//!
//! Frames are named in variable names, never implied: `t_tgt_from_src` maps a point of the
//! source frame into the target frame, `p_tgt = R p_src + t`. Transforms are
//! [`nalgebra::Isometry3<f64>`]: registration composes and inverts them, and f64 keeps the
//! composition exact enough for scans with large world coordinates.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::error::{Error, Result};

/// Largest deviation from orthonormality (‖RᵀR − I‖∞) accepted when reading a rotation.
/// Published ground truth is not exact: 3DMatch's `gt.log` has rotations off by 1.2e-4, so
/// 1e-3 accepts real files while still rejecting a 1 % scale or any shear worth the name.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// Interprets a homogeneous 4×4 matrix as a rigid transform.
///
/// The rotation block is re-orthonormalised (nearest rotation, by SVD) after the check, so
/// that a matrix printed with limited precision composes without drift.
///
/// # Errors
/// [`Error::InvalidParameter`] if the last row is not `0 0 0 1`, the rotation block is not
/// orthonormal within [`ORTHONORMAL_TOLERANCE`], its determinant is negative (a reflection), or
/// an entry is not finite.
pub fn isometry_from_matrix(m: &Matrix4<f64>) -> Result<Isometry3<f64>> {
    let invalid = |reason: &'static str| Error::InvalidParameter {
        op: "isometry_from_matrix",
        name: "matrix",
        value: format!("{m}"),
        reason,
    };
    if m.iter().any(|v| !v.is_finite()) {
        return Err(invalid("non-finite entry"));
    }
    let last = m.row(3);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(invalid("last row is not 0 0 0 1"));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let gram_error = (r.transpose() * r - Matrix3::identity()).abs().max();
    if gram_error > ORTHONORMAL_TOLERANCE {
        return Err(invalid("rotation block is not orthonormal"));
    }
    if r.determinant() < 0.0 {
        return Err(invalid("rotation block is a reflection"));
    }
    let svd = r.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(invalid("rotation block has no singular value decomposition"));
    };
    // The nearest rotation U Vᵀ, in closed form at every angle. (nalgebra's iterative
    // `Rotation3::from_matrix` starts at the identity, where the correction toward an exact
    // half turn is zero: it read such a pose as the identity.)
    let nearest = Rotation3::from_matrix_unchecked(u * v_t);
    let rotation = UnitQuaternion::from_rotation_matrix(&nearest);
    let t = m.fixed_view::<3, 1>(0, 3);
    Ok(Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rotation))
}

/// The transform as four rows of four numbers, the layout of `T_*.txt` files and of the CLI's
/// JSON output.
pub fn matrix_rows(t: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = t.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// Relative rotation error in degrees, the angle of `R_a R_bᵀ`: the RRE of the 3DMatch and
/// ETH protocols, `acos((tr(R_a R_bᵀ) − 1) / 2)`.
///
/// Computed as `2 atan2(‖q.xyz‖, |q.w|)` of the relative quaternion, which equals the `acos`
/// form but keeps full precision for small angles (`acos` near 1 cannot resolve 1e-6°).
pub fn rotation_error_deg(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let q = a.rotation * b.rotation.inverse();
    (2.0 * q.imag().norm().atan2(q.w.abs())).to_degrees()
}

/// Relative translation error in metres, `‖t_a − t_b‖`, the RTE of the same protocols.
pub fn translation_error_m(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    #[test]
    fn round_trip_through_matrix() {
        let t = Isometry3::new(Vector3::new(0.5, -2.0, 3.0), Vector3::new(0.3, -0.2, 1.1));
        let back = isometry_from_matrix(&t.to_homogeneous()).unwrap();
        assert!(rotation_error_deg(&t, &back) < 1e-6);
        assert!(translation_error_m(&t, &back) < 1e-12);
        assert_eq!(matrix_rows(&t)[3], [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn half_turns_and_printed_matrices_round_trip() {
        // A half turn is where an iterative polar decomposition started at the identity
        // stalls (simulate-scans' 90° view is one), and printing rounds the matrix.
        let axes = [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(1.0, -2.0, 0.5)];
        for axis in axes {
            for angle_deg in [90.0, 150.0, 179.0, 180.0] {
                let t = Isometry3::new(
                    Vector3::new(0.1, 0.2, 0.3),
                    axis.normalize() * f64::to_radians(angle_deg),
                );
                let back = isometry_from_matrix(&t.to_homogeneous()).unwrap();
                assert!(rotation_error_deg(&t, &back) < 1e-6, "{axis:?} {angle_deg}°");
                // The same matrix printed to 9 decimals, as the pose files are.
                let printed = t.to_homogeneous().map(|v| (v * 1e9).round() / 1e9);
                let back = isometry_from_matrix(&printed).unwrap();
                assert!(rotation_error_deg(&t, &back) < 1e-6, "printed {axis:?} {angle_deg}°");
            }
        }
    }

    #[test]
    fn rejects_scaled_reflected_and_projective_matrices() {
        let mut scaled = Matrix4::identity();
        scaled[(0, 0)] = 1.01;
        assert!(isometry_from_matrix(&scaled).is_err());
        let mut reflection = Matrix4::identity();
        reflection[(2, 2)] = -1.0;
        assert!(isometry_from_matrix(&reflection).is_err());
        let mut projective = Matrix4::identity();
        projective[(3, 0)] = 0.1;
        assert!(isometry_from_matrix(&projective).is_err());
        let mut nan = Matrix4::identity();
        nan[(0, 3)] = f64::NAN;
        assert!(isometry_from_matrix(&nan).is_err());
    }

    #[test]
    fn known_rotation_error() {
        let a = Isometry3::identity();
        let b = Isometry3::new(Vector3::zeros(), Vector3::x() * 30f64.to_radians());
        assert!((rotation_error_deg(&a, &b) - 30.0).abs() < 1e-9);
        assert!((rotation_error_deg(&b, &a) - 30.0).abs() < 1e-9);
    }
}
