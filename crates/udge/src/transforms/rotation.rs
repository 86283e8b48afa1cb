//! `Random3AxisRotation` (../shared/SPEC.md §3.3): a random angle per axis, the three axis
//! rotations composed in a random order.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng as _;
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;

use super::Transform;
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// One drawn axis rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisRotation {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// The angle, radians.
    pub angle_rad: f64,
}

/// Rotates by θ_a ~ U(−r_a, r_a) about each axis with r_a > 0, the axis rotations applied
/// in a random order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Random3AxisRotation {
    max_angle_deg: [f64; 3],
}

impl Random3AxisRotation {
    /// Per-axis ranges `r = [rx, ry, rz]` in degrees, each in `[0, 360]`; an axis with 0
    /// does not rotate.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a range outside `[0, 360]`.
    pub fn new(max_angle_deg: [f64; 3]) -> Result<Self> {
        for (a, r) in max_angle_deg.iter().enumerate() {
            if !(0.0..=360.0).contains(r) {
                return Err(invalid(
                    format!("max_angle_deg[{a}]"),
                    r,
                    "must be within [0, 360] degrees",
                ));
            }
        }
        Ok(Self { max_angle_deg })
    }

    /// The axis rotations of one draw, in the order they are applied (first applied first).
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> Vec<AxisRotation> {
        let mut steps: Vec<AxisRotation> = (0..3)
            .filter(|&a| self.max_angle_deg[a] > 0.0)
            .map(|axis| {
                let r = self.max_angle_deg[axis].to_radians();
                AxisRotation { axis, angle_rad: rng.random_range(-r..r) }
            })
            .collect();
        steps.shuffle(rng);
        steps
    }

    /// One random rotation matrix: `R = M_last ⋯ M_first`.
    pub fn draw_matrix(&self, rng: &mut ChaCha8Rng) -> Matrix3<f64> {
        compose(&self.draw(rng))
    }
}

/// The matrix of axis rotations applied in order.
pub(crate) fn compose(steps: &[AxisRotation]) -> Matrix3<f64> {
    steps.iter().fold(Matrix3::identity(), |acc, s| {
        let axis = Vector3::ith_axis(s.axis);
        Rotation3::from_axis_angle(&axis, s.angle_rad).into_inner() * acc
    })
}

impl Transform for Random3AxisRotation {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        let r = self.draw_matrix(rng);
        cloud.apply_linear(&r)
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::PointCloud;
    use nalgebra::Point3;
    use rand::SeedableRng as _;

    use super::*;

    #[test]
    fn angles_are_uniform_in_the_requested_ranges() {
        let rot = Random3AxisRotation::new([10.0, 0.0, 90.0]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut per_axis: [Vec<f64>; 3] = Default::default();
        let mut x_first = 0usize;
        let n = 4000;
        for _ in 0..n {
            let steps = rot.draw(&mut rng);
            assert_eq!(steps.len(), 2, "the y axis has range 0 and must not rotate");
            x_first += usize::from(steps[0].axis == 0);
            for s in steps {
                per_axis[s.axis].push(s.angle_rad.to_degrees());
            }
        }
        for (axis, r) in [(0usize, 10.0f64), (2, 90.0)] {
            let v = &per_axis[axis];
            assert!(v.iter().all(|a| a.abs() <= r));
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / v.len() as f64;
            // U(−r, r): mean 0, variance r²/3.
            assert!(mean.abs() < 0.05 * r, "axis {axis}: mean {mean}");
            assert!((var / (r * r / 3.0) - 1.0).abs() < 0.06, "axis {axis}: var {var}");
        }
        let frac = x_first as f64 / n as f64;
        assert!((frac - 0.5).abs() < 0.04, "order not shuffled: x first {frac}");
    }

    #[test]
    fn rotating_about_z_only_matches_the_drawn_angle_statistics() {
        // Apply the transform itself and recover the angle from the moved point.
        let rot = Random3AxisRotation::new([0.0, 0.0, 30.0]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let base = TrackedCloud::new(PointCloud::new(vec![Point3::new(1.0, 0.0, 0.5)])).unwrap();
        let angles: Vec<f64> = (0..3000)
            .map(|_| {
                let p = rot.apply(base.clone(), &mut rng).unwrap().cloud().positions()[0];
                assert!((p.z - 0.5).abs() < 1e-6 && ((p.x * p.x + p.y * p.y) - 1.0).abs() < 1e-5);
                f64::from(p.y.atan2(p.x)).to_degrees()
            })
            .collect();
        assert!(angles.iter().all(|a| a.abs() <= 30.0 + 1e-3));
        let std = (angles.iter().map(|a| a * a).sum::<f64>() / angles.len() as f64).sqrt();
        assert!((std - 30.0 / 3f64.sqrt()).abs() < 0.6, "std {std}");
    }

    #[test]
    fn composition_order_is_first_applied_rightmost() {
        let steps = [
            AxisRotation { axis: 0, angle_rad: std::f64::consts::FRAC_PI_2 },
            AxisRotation { axis: 2, angle_rad: std::f64::consts::FRAC_PI_2 },
        ];
        // y →(Rx 90°) z →(Rz 90°) z.
        let m = compose(&steps);
        assert!((m * Vector3::y() - Vector3::z()).norm() < 1e-12);
        assert!(Random3AxisRotation::new([400.0, 0.0, 0.0]).is_err());
        assert!(Random3AxisRotation::new([-1.0, 0.0, 0.0]).is_err());
    }
}
