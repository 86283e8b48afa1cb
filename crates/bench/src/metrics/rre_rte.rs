//! Relative rotation / translation errors and the success flag with per-dataset thresholds
//! (../shared/SPEC.md §4.1 step 7): `RRE = angle(R_gt R_estᵀ)` in degrees,
//! `RTE = ‖t_gt − t_est‖` in metres, success iff `RRE < rotation_deg` **and**
//! `RTE < translation_m` (strict, as TP3D compares).

use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use nalgebra::Isometry3;

/// Success thresholds of one dataset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuccessThresholds {
    /// A registration succeeds only if its RRE is strictly below this (degrees).
    pub rotation_deg: f64,
    /// A registration succeeds only if its RTE is strictly below this (metres).
    pub translation_m: f64,
}

impl SuccessThresholds {
    /// 3DMatch / 3DLoMatch: 15° / 0.3 m (TP3D `fragment3dmatch` config).
    pub fn three_dmatch() -> Self {
        Self { rotation_deg: 15.0, translation_m: 0.3 }
    }

    /// ETH: 4° / 0.15 m.
    pub fn eth() -> Self {
        Self { rotation_deg: 4.0, translation_m: 0.15 }
    }

    /// TUM RGB-D: 4° / 0.15 m.
    pub fn tum() -> Self {
        Self { rotation_deg: 4.0, translation_m: 0.15 }
    }
}

/// The errors of one estimate against its ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegistrationErrors {
    /// Relative rotation error, degrees.
    pub rre_deg: f64,
    /// Relative translation error, metres.
    pub rte_m: f64,
    /// `rre_deg < rotation_deg && rte_m < translation_m`.
    pub success: bool,
}

/// RRE, RTE and the success flag of `t_est` against `t_gt` (both in the same frame
/// convention, e.g. `t_tgt_from_src`). Never fails: non-finite transforms give NaN errors,
/// which are never a success.
pub fn registration_errors(
    t_est: &Isometry3<f64>,
    t_gt: &Isometry3<f64>,
    thresholds: &SuccessThresholds,
) -> RegistrationErrors {
    let rre_deg = rotation_error_deg(t_gt, t_est);
    let rte_m = translation_error_m(t_gt, t_est);
    let success = rre_deg < thresholds.rotation_deg && rte_m < thresholds.translation_m;
    RegistrationErrors { rre_deg, rte_m, success }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    #[test]
    fn thirty_degrees_about_x_fails_at_fifteen() {
        let gt = Isometry3::identity();
        let est = Isometry3::new(Vector3::zeros(), Vector3::x() * 30f64.to_radians());
        let e = registration_errors(&est, &gt, &SuccessThresholds::three_dmatch());
        assert!((e.rre_deg - 30.0).abs() < 1e-9);
        assert!(e.rte_m.abs() < 1e-15);
        assert!(!e.success);
    }

    #[test]
    fn thresholds_are_strict_and_per_dataset() {
        // Both poses share a 1 m offset; the estimate is 10° and 0.2 m off.
        let gt = Isometry3::translation(1.0, 0.0, 0.0);
        let est = Isometry3::new(Vector3::new(1.2, 0.0, 0.0), Vector3::z() * 10f64.to_radians());
        let e = registration_errors(&est, &gt, &SuccessThresholds::three_dmatch());
        assert!((e.rre_deg - 10.0).abs() < 1e-9 && (e.rte_m - 0.2).abs() < 1e-12);
        assert!(e.success);
        assert!(!registration_errors(&est, &gt, &SuccessThresholds::eth()).success);
        assert!(!registration_errors(&est, &gt, &SuccessThresholds::tum()).success);
        // RTE exactly at the threshold is a failure.
        let at = Isometry3::translation(0.3, 0.0, 0.0);
        let e =
            registration_errors(&at, &Isometry3::identity(), &SuccessThresholds::three_dmatch());
        assert_eq!(e.rte_m, 0.3);
        assert!(!e.success);
    }
}
