//! The rotation stage (SPEC §5 step 5): GNC-TLS over rotation measurements `d_k ≈ R s_k`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Iteration cap of the 3×3 SVD (it converges in a handful).
const SVD_MAX_ITERATIONS: usize = 256;

/// Parameters of [`gnc_tls_rotation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GncTlsParams {
    /// Noise bound `β_R` of one measurement, metres: `c² = β_R²` (1e-2 when below 1e-16).
    pub noise_bound_m: f64,
    /// Factor multiplying μ each iteration, > 1.
    pub gnc_factor: f64,
    /// Most iterations, ≥ 1.
    pub max_iterations: usize,
    /// Stop when the cost changes by less than this, m².
    pub cost_threshold_m2: f64,
}

/// What [`gnc_tls_rotation`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationEstimate {
    /// The rotation.
    pub rotation: Rotation3<f64>,
    /// Final weight of each measurement, in `[0, 1]`.
    pub weights: Vec<f64>,
    /// `weights[k] ≥ 0.5`.
    pub inliers: Vec<bool>,
    /// Iterations run.
    pub iterations: usize,
    /// Singular values of `Σ_{inliers} s_k d_kᵀ`, descending: the rotation is determined
    /// only when the second is well above zero (measurements not all parallel).
    pub inlier_singular_values: Vector3<f64>,
}

/// `argmin_R Σ w_k ‖d_k − R s_k‖²` (Horn/Kabsch without centring: the measurements are
/// already differences), with the singular values of `H = Σ w s dᵀ`. `H = U S Vᵀ`,
/// `R = V Uᵀ`, the third column of `V` negated when `det U · det V < 0`.
pub fn weighted_rotation(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    weights: &[f64],
) -> (Rotation3<f64>, Vector3<f64>) {
    let mut h = Matrix3::zeros();
    for ((s, d), &w) in src.iter().zip(dst).zip(weights) {
        if w > 0.0 {
            h += (s * w) * d.transpose();
        }
    }
    let Some(svd) = h.try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS) else {
        return (Rotation3::identity(), Vector3::zeros());
    };
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (Rotation3::identity(), Vector3::zeros());
    };
    let mut v = v_t.transpose();
    if u.determinant() * v.determinant() < 0.0 {
        v.column_mut(2).neg_mut();
    }
    let r = v * u.transpose();
    // Re-orthonormalise the product of two orthogonal matrices against rounding.
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let rotation = UnitQuaternion::new_normalize(q.into_inner()).to_rotation_matrix();
    let mut sigma = svd.singular_values;
    sigma.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    (rotation, sigma)
}

/// GNC-TLS exactly as SPEC §5 step 5 lists it: weights 1; each iteration solves the weighted
/// rotation, computes squared residuals, initialises `μ = 1/(2·max r²/c² − 1)` at the first
/// (stopping at once if `μ ≤ 0`: every residual is already within the bound), updates the
/// weights with the TLS rule between `th1 = (μ+1)/μ·c²` and `th2 = μ/(μ+1)·c²`, multiplies
/// μ by the factor and stops once the cost (with the previous weights) changes by less than
/// the threshold. Inliers are the measurements of weight ≥ 0.5.
pub fn gnc_tls_rotation(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    params: &GncTlsParams,
) -> RotationEstimate {
    let n = src.len().min(dst.len());
    let mut c2 = params.noise_bound_m * params.noise_bound_m;
    if c2 < 1e-16 {
        c2 = 1e-2;
    }
    let mut weights = vec![1.0; n];
    let mut residuals = vec![0.0; n];
    let mut rotation = Rotation3::identity();
    let mut mu = 1.0;
    let mut prev_cost = f64::INFINITY;
    let mut iterations = 0;
    for it in 0..params.max_iterations {
        iterations = it + 1;
        rotation = weighted_rotation(&src[..n], &dst[..n], &weights).0;
        for k in 0..n {
            residuals[k] = (dst[k] - rotation * src[k]).norm_squared();
        }
        if it == 0 {
            let max_residual = residuals.iter().copied().fold(0.0, f64::max);
            mu = 1.0 / (2.0 * max_residual / c2 - 1.0);
            if mu <= 0.0 {
                break;
            }
        }
        let th1 = (mu + 1.0) / mu * c2;
        let th2 = mu / (mu + 1.0) * c2;
        let mut cost = 0.0;
        for (w, &r2) in weights.iter_mut().zip(&residuals) {
            cost += *w * r2;
            *w = if r2 >= th1 {
                0.0
            } else if r2 <= th2 {
                1.0
            } else {
                (c2 * mu * (mu + 1.0) / r2).sqrt() - mu
            };
        }
        mu *= params.gnc_factor;
        let converged = (cost - prev_cost).abs() < params.cost_threshold_m2;
        prev_cost = cost;
        if converged {
            break;
        }
    }
    let inliers: Vec<bool> = weights.iter().map(|&w| w >= 0.5).collect();
    let inlier_weights: Vec<f64> = inliers.iter().map(|&b| f64::from(u8::from(b))).collect();
    let (_, inlier_singular_values) = weighted_rotation(&src[..n], &dst[..n], &inlier_weights);
    RotationEstimate { rotation, weights, inliers, iterations, inlier_singular_values }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Angle between two rotations, radians; through quaternions, which stay accurate near
    /// zero (the matrix form's `acos` returns NaN just above 1).
    fn angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
        UnitQuaternion::from_rotation_matrix(a).angle_to(&UnitQuaternion::from_rotation_matrix(b))
    }

    fn params() -> GncTlsParams {
        GncTlsParams {
            noise_bound_m: 0.05,
            gnc_factor: 1.4,
            max_iterations: 100,
            cost_threshold_m2: 1e-12,
        }
    }

    fn measurements(outliers: &[usize]) -> (Rotation3<f64>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let truth = UnitQuaternion::from_euler_angles(0.4, -1.1, 2.5).to_rotation_matrix();
        let src: Vec<Vector3<f64>> = (0..60)
            .map(|k| {
                let a = k as f64 * 0.37;
                Vector3::new(a.cos(), a.sin() * 1.5, (2.0 * a).sin()) * (1.0 + 0.01 * k as f64)
            })
            .collect();
        let mut dst: Vec<Vector3<f64>> = src.iter().map(|s| truth * s).collect();
        for &k in outliers {
            dst[k] = Vector3::new(-dst[k].y, dst[k].z * 2.0, dst[k].x + 1.0);
        }
        (truth, src, dst)
    }

    #[test]
    fn exact_measurements_stop_at_once() {
        let (truth, src, dst) = measurements(&[]);
        let est = gnc_tls_rotation(&src, &dst, &params());
        assert_eq!(est.iterations, 1);
        assert!(angle(&est.rotation, &truth) < 1e-9);
        assert!(est.inliers.iter().all(|&b| b));
        assert!(est.inlier_singular_values[1] > 1.0);
    }

    #[test]
    fn rejects_outlier_measurements() {
        let outliers: Vec<usize> = (0..60).step_by(3).collect();
        let (truth, src, dst) = measurements(&outliers);
        let est = gnc_tls_rotation(&src, &dst, &params());
        assert!(angle(&est.rotation, &truth) < 1e-9, "{}", angle(&est.rotation, &truth));
        for (k, &inlier) in est.inliers.iter().enumerate() {
            assert_eq!(inlier, !outliers.contains(&k), "measurement {k}");
        }
        assert!(est.iterations > 1 && est.iterations <= 100);
    }

    #[test]
    fn parallel_measurements_are_flagged_undetermined() {
        let src = vec![Vector3::new(1.0, 2.0, 0.5); 10];
        let dst = src.clone();
        let est = gnc_tls_rotation(&src, &dst, &params());
        let sigma = est.inlier_singular_values;
        assert!(sigma[1] <= 1e-10 * sigma[0], "{sigma:?}");
    }
}
