//! `FixedSphereDropout` (../shared/SPEC.md §3.3): a hole around the scanner, where a
//! terrestrial scan is densest and least like the rest of the scene.

use nalgebra::Point3;
use rand_chacha::ChaCha8Rng;

use super::{Transform, non_empty};
use crate::error::{Error, Result};
use crate::param::{Scalar, ValidRange};
use crate::tracked::TrackedCloud;

/// Removes the points within `radius_m` of the cloud point nearest the sensor (the
/// reference's `pos[ind_sensors]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedSphereDropout {
    radius_m: Scalar,
}

impl FixedSphereDropout {
    /// A dropout sphere of `radius_m`, re-drawn on every call (ETH: U(0.4, 1.5)).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a non-positive radius.
    pub fn new(radius_m: Scalar) -> Result<Self> {
        radius_m.validate("fixed_sphere_dropout.radius_m", ValidRange::POSITIVE)?;
        Ok(Self { radius_m })
    }
}

impl Transform for FixedSphereDropout {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        non_empty(&cloud, "FixedSphereDropout")?;
        let sensor = cloud.sensor_m().ok_or(Error::NoSensor { op: "FixedSphereDropout" })?;
        let centre = nearest_point(cloud.cloud().positions(), &sensor);
        let r = self.radius_m.sample(rng) as f32;
        let r2 = r * r;
        cloud.retain("FixedSphereDropout", |p| (p - centre).norm_squared() > r2)
    }
}

/// The point of `points` nearest `q` (a linear scan: once per call, cheaper than a tree).
fn nearest_point(points: &[Point3<f32>], q: &Point3<f32>) -> Point3<f32> {
    points
        .iter()
        .copied()
        .min_by(|a, b| (a - q).norm_squared().total_cmp(&(b - q).norm_squared()))
        .unwrap_or(*q)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn removes_exactly_the_ball_around_the_point_nearest_the_sensor() {
        let base = uniform_cube(20_000, 0.0, 4.0, 5);
        let sensor = Point3::new(2.0f32, 2.0, -3.0);
        let centre = nearest_point(base.cloud().positions(), &sensor);
        assert!(centre.z < 0.1, "the nearest point lies on the bottom face side");
        let t = FixedSphereDropout::new(Scalar::Fixed(1.0)).unwrap();
        let out =
            t.apply(base.clone().with_sensor(sensor), &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert!(out.cloud().positions().iter().all(|p| (p - centre).norm() > 1.0));
        let outside =
            base.cloud().positions().iter().filter(|p| (*p - centre).norm() > 1.0).count();
        assert_eq!(out.len(), outside);
        // Half a unit ball of volume 2.09 m³ out of 64 m³: about 3 % removed.
        let removed = 1.0 - out.len() as f64 / base.len() as f64;
        assert!((removed - 0.0327).abs() < 0.006, "removed {removed}");
        assert!(matches!(
            t.apply(base, &mut ChaCha8Rng::seed_from_u64(1)),
            Err(Error::NoSensor { .. })
        ));
    }
}
