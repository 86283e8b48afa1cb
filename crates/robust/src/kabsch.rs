//! Least-squares rigid alignment of matched points: Kabsch, i.e. Umeyama without scale.
//!
//! Given pairs `(s_k, t_k)` and weights `w_k ≥ 0`, finds the rotation `R` and translation `t`
//! minimising `Σ w_k ‖R s_k + t − t_k‖²`: centre both sides on their weighted centroids, take
//! the SVD `H = U Σ Vᵀ` of the cross-covariance `H = Σ w_k s'_k t'_kᵀ`, and set
//! `R = V diag(1, 1, det(V Uᵀ)) Uᵀ` (the last factor turns a reflection into the nearest
//! proper rotation), `t = t̄ − R s̄`.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};

/// Relative tolerance of the rank test: the input is collinear when the second singular value
/// of the centred cross-covariance is at most this fraction of the first.
///
/// Singular values scale with squared lengths, so 1e-10 flags point sets whose width is below
/// about 1e-5 of their length: far beyond the 1e-7 resolution of f32 scans, so a genuinely
/// planar or spatial sample is never rejected, while exactly collinear input (ratio ~1e-16 after
/// rounding) always is.
pub const RANK_TOLERANCE: f64 = 1e-10;

/// Relative tolerance of the coincidence test: a side is coincident when the RMS distance of
/// its points to their centroid is at most this fraction of its largest coordinate magnitude
/// (what rounding in the centroid alone can produce is ~1e-16 of it).
pub const COINCIDENCE_TOLERANCE: f64 = 1e-9;

/// Iteration cap of the 3×3 SVD; it converges in a handful, the cap only guards against a
/// pathological input looping forever.
const SVD_MAX_ITERATIONS: usize = 256;

/// The rigid transform `t_tgt_from_src` that best maps `src[k]` onto `tgt[k]` in the least-
/// squares sense, every pair weighted equally.
///
/// # Errors
/// - [`Error::TooFewCorrespondences`] for fewer than 3 pairs;
/// - [`Error::LengthMismatch`] if `src` and `tgt` differ in length;
/// - [`Error::InvalidInput`] for a non-finite coordinate;
/// - [`Error::Degenerate`] when the points do not determine a rotation: coincident, or
///   collinear (rank of the centred cross-covariance below 2, see [`RANK_TOLERANCE`]).
pub fn kabsch(src: &[Point3<f64>], tgt: &[Point3<f64>]) -> Result<Isometry3<f64>> {
    const OP: &str = "kabsch";
    check_points(OP, src, tgt)?;
    fit_unchecked(OP, src, tgt, None)
}

/// Like [`kabsch`] with a weight per pair: minimises `Σ w_k ‖R s_k + t − t_k‖²`. Pairs of
/// weight 0 do not influence the result at all (they are how a caller drops outliers without
/// copying).
///
/// # Errors
/// Those of [`kabsch`], plus:
/// - [`Error::LengthMismatch`] if `weights` is not as long as `src`;
/// - [`Error::InvalidInput`] for a negative or non-finite weight;
/// - [`Error::Degenerate`] if the weights sum to zero, or the positively weighted points are
///   coincident or collinear.
pub fn kabsch_weighted(
    src: &[Point3<f64>],
    tgt: &[Point3<f64>],
    weights: &[f64],
) -> Result<Isometry3<f64>> {
    const OP: &str = "kabsch_weighted";
    check_points(OP, src, tgt)?;
    if weights.len() != src.len() {
        return Err(Error::LengthMismatch {
            op: OP,
            what: "weights",
            got: weights.len(),
            expected: src.len(),
        });
    }
    if let Some(bad) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return Err(Error::InvalidInput {
            op: OP,
            name: "weight",
            value: bad.to_string(),
            reason: "weights must be finite and non-negative",
        });
    }
    fit_unchecked(OP, src, tgt, Some(weights))
}

fn check_points(op: &'static str, src: &[Point3<f64>], tgt: &[Point3<f64>]) -> Result<()> {
    if src.len() != tgt.len() {
        return Err(Error::LengthMismatch { op, what: "tgt", got: tgt.len(), expected: src.len() });
    }
    if src.len() < 3 {
        return Err(Error::TooFewCorrespondences { op, needed: 3, got: src.len() });
    }
    if let Some(bad) = src.iter().chain(tgt).find(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidInput {
            op,
            name: "point",
            value: format!("{:?}", bad.coords.as_slice()),
            reason: "every coordinate must be finite",
        });
    }
    Ok(())
}

/// The solver behind [`kabsch`] and [`kabsch_weighted`], without their input checks: callers
/// guarantee equal lengths, finite coordinates and (if given) finite non-negative weights of the
/// same length. Allocation-free, so RANSAC can call it once per hypothesis.
pub(crate) fn fit_unchecked(
    op: &'static str,
    src: &[Point3<f64>],
    tgt: &[Point3<f64>],
    weights: Option<&[f64]>,
) -> Result<Isometry3<f64>> {
    let weight = |k: usize| weights.map_or(1.0, |w| w[k]);

    let mut total = 0.0;
    let mut sum_src = Vector3::zeros();
    let mut sum_tgt = Vector3::zeros();
    let mut magnitude_src = 0.0f64;
    let mut magnitude_tgt = 0.0f64;
    for (k, (s, t)) in src.iter().zip(tgt).enumerate() {
        let w = weight(k);
        if w > 0.0 {
            total += w;
            sum_src += s.coords * w;
            sum_tgt += t.coords * w;
            magnitude_src = magnitude_src.max(s.coords.amax());
            magnitude_tgt = magnitude_tgt.max(t.coords.amax());
        }
    }
    if total <= 0.0 {
        return Err(Error::Degenerate { op, reason: "the weights sum to zero" });
    }
    let centroid_src = sum_src / total;
    let centroid_tgt = sum_tgt / total;

    // A second pass on centred coordinates: accumulating Σ s tᵀ and subtracting the centroid
    // product afterwards loses every digit for scans far from the origin.
    let mut h = Matrix3::zeros();
    let mut spread_src = 0.0;
    let mut spread_tgt = 0.0;
    for (k, (s, t)) in src.iter().zip(tgt).enumerate() {
        let w = weight(k);
        if w > 0.0 {
            let ds = s.coords - centroid_src;
            let dt = t.coords - centroid_tgt;
            h += (ds * w) * dt.transpose();
            spread_src += w * ds.norm_squared();
            spread_tgt += w * dt.norm_squared();
        }
    }
    let rms_src = (spread_src / total).sqrt();
    let rms_tgt = (spread_tgt / total).sqrt();
    if rms_src <= COINCIDENCE_TOLERANCE * magnitude_src
        || rms_tgt <= COINCIDENCE_TOLERANCE * magnitude_tgt
    {
        return Err(Error::Degenerate { op, reason: "the points are coincident" });
    }

    let degenerate_svd =
        Error::Degenerate { op, reason: "the SVD of the cross-covariance did not converge" };
    let svd = h.try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS).ok_or(degenerate_svd)?;
    let sigma = svd.singular_values;
    // `try_svd` sorts the singular values in decreasing order.
    if sigma[1] <= RANK_TOLERANCE * sigma[0] {
        return Err(Error::Degenerate {
            op,
            reason: "the points are collinear (cross-covariance of rank < 2)",
        });
    }
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(Error::Degenerate { op, reason: "the SVD returned no singular vectors" });
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    // Re-normalise: the quaternion extraction is exact only up to rounding, and callers compose
    // these transforms many times (ICP).
    let rotation = UnitQuaternion::new_normalize(rotation.into_inner());
    let translation = centroid_tgt - rotation * centroid_src;
    Ok(Isometry3::from_parts(Translation3::from(translation), rotation))
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::testkit::random_isometry;

    /// The rotation angle between two transforms, radians. [`rotation_error_deg`] goes
    /// through `acos`, which cannot resolve angles below ~1e-8 rad.
    fn angle_rad(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        a.rotation.angle_to(&b.rotation)
    }

    fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.5..1.5),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_random_transforms_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for n in [3, 4, 10, 500] {
            for _ in 0..50 {
                let truth = random_isometry(&mut rng, 2.0);
                let src = random_points(&mut rng, n);
                let tgt: Vec<_> = src.iter().map(|p| truth * p).collect();
                let est = kabsch(&src, &tgt).unwrap();
                let angle = angle_rad(&est, &truth);
                // nalgebra's 3×3 SVD goes through the eigenvectors of HᵀH, which squares the
                // condition number: thin 3-point triangles lose a few digits (~3e-11 rad seen).
                assert!(angle < 1e-9, "n = {n}: {angle:e} rad");
                assert!(translation_error_m(&est, &truth) < 1e-9, "n = {n}");
            }
        }
    }

    #[test]
    fn recovers_far_from_origin() {
        // Scan coordinates in a national grid: 1e5..1e6 m.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let offset = Vector3::new(4.5e5, 5.3e6, 300.0);
        let truth = random_isometry(&mut rng, 1.0);
        let src: Vec<_> = random_points(&mut rng, 100).into_iter().map(|p| p + offset).collect();
        let tgt: Vec<_> = src.iter().map(|p| truth * p).collect();
        let est = kabsch(&src, &tgt).unwrap();
        // Centred coordinates keep ~1e-10 m of the 5e6 m inputs, so the rotation is good to
        // ~1e-10 rad; the translation then carries that error times the 5e6 m lever arm, so
        // compare the mapped points instead.
        assert!(angle_rad(&est, &truth) < 1e-9);
        let worst = src.iter().map(|p| (est * p - truth * p).norm()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    fn zero_weights_ignore_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let truth = random_isometry(&mut rng, 1.0);
        let src = random_points(&mut rng, 60);
        let mut tgt: Vec<_> = src.iter().map(|p| truth * p).collect();
        let mut weights = vec![1.0; src.len()];
        for k in (0..src.len()).step_by(3) {
            tgt[k] = Point3::new(rng.random(), rng.random(), rng.random());
            weights[k] = 0.0;
        }
        assert!(rotation_error_deg(&kabsch(&src, &tgt).unwrap(), &truth) > 1.0);
        let est = kabsch_weighted(&src, &tgt, &weights).unwrap();
        assert!(angle_rad(&est, &truth) < 1e-9);
        assert!(translation_error_m(&est, &truth) < 1e-9);
    }

    #[test]
    fn weights_scale_invariantly() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let src = random_points(&mut rng, 20);
        let tgt = random_points(&mut rng, 20);
        let w: Vec<f64> = (0..20).map(|_| rng.random_range(0.1..2.0)).collect();
        let w10: Vec<f64> = w.iter().map(|v| v * 10.0).collect();
        let a = kabsch_weighted(&src, &tgt, &w).unwrap();
        let b = kabsch_weighted(&src, &tgt, &w10).unwrap();
        assert!(angle_rad(&a, &b) < 1e-9);
        assert!(translation_error_m(&a, &b) < 1e-9);
    }

    #[test]
    fn rejects_bad_inputs() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        let tri = vec![p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        assert!(matches!(
            kabsch(&tri[..2], &tri[..2]),
            Err(Error::TooFewCorrespondences { needed: 3, got: 2, .. })
        ));
        assert!(matches!(kabsch(&tri, &tri[..2]), Err(Error::LengthMismatch { .. })));
        let mut nan = tri.clone();
        nan[1].y = f64::NAN;
        assert!(matches!(kabsch(&nan, &tri), Err(Error::InvalidInput { .. })));
        assert!(matches!(
            kabsch_weighted(&tri, &tri, &[1.0, -1.0, 1.0]),
            Err(Error::InvalidInput { .. })
        ));
        assert!(matches!(
            kabsch_weighted(&tri, &tri, &[1.0, 1.0]),
            Err(Error::LengthMismatch { .. })
        ));
        assert!(matches!(kabsch_weighted(&tri, &tri, &[0.0; 3]), Err(Error::Degenerate { .. })));
        // Only two points carry weight: they span a line.
        assert!(matches!(
            kabsch_weighted(&tri, &tri, &[1.0, 1.0, 0.0]),
            Err(Error::Degenerate { .. })
        ));
    }

    #[test]
    fn collinear_and_coincident_are_degenerate() {
        let line: Vec<_> = (0..10)
            .map(|i| Point3::new(0.3 * i as f64, 0.1 * i as f64 + 2.0, -0.2 * i as f64))
            .collect();
        let t = Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.1, 0.2, 0.3));
        let moved: Vec<_> = line.iter().map(|p| t * p).collect();
        assert!(matches!(kabsch(&line, &moved), Err(Error::Degenerate { .. })));
        let same = vec![Point3::new(1.0, 2.0, 3.0); 5];
        assert!(matches!(kabsch(&same, &moved[..5]), Err(Error::Degenerate { .. })));
        let origin = vec![Point3::origin(); 4];
        assert!(matches!(kabsch(&origin, &origin), Err(Error::Degenerate { .. })));
    }
}
