//! `VirtualView` (ours, not in the reference; docs/MODELS.md): the cloud re-sampled as an
//! orthographic range scanner turned away from the original one would see it.
//!
//! Two crops of one scan share their sampling pattern exactly; two real scans of the same
//! surface do not: a surface seen head-on by one scanner is seen obliquely by the next, with
//! fewer points and other parts hidden. Applied to each side of a pair, this transform gives
//! the two sides that difference while keeping the exact correspondences of the ids.

use std::collections::HashMap;

use nalgebra::{Unit, Vector3};
use rand_chacha::ChaCha8Rng;

use super::{Random3AxisRotation, Transform, non_empty};
use crate::error::{Error, Result, invalid};
use crate::param::{Scalar, ValidRange};
use crate::tracked::TrackedCloud;

/// Turns the viewing direction `toward_sensor` by a [`Random3AxisRotation`] of
/// `max_turn_deg`, projects the points orthographically onto a grid of `pixel_m` squares
/// perpendicular to it, and keeps in every pixel the one point nearest the turned sensor
/// (largest coordinate along the turned direction; the first such row on ties).
///
/// The kept rows stay in their input order. A surface at angle θ to the view keeps about
/// `cos θ` of the points a head-on one keeps, and a surface behind another one from the new
/// view is dropped, as in a real scan from there. `pixel_m` is the new scanner's sample
/// spacing: somewhat above the cloud's own spacing, so that a front surface leaves no empty
/// pixel through which the surface behind it would show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualView {
    toward_sensor: Unit<Vector3<f64>>,
    turn: Random3AxisRotation,
    pixel_m: Scalar,
}

impl VirtualView {
    /// A view from `toward_sensor` (the direction from the cloud to its original scanner,
    /// in the cloud's frame; any length but zero) turned by up to `max_turn_deg` about each
    /// axis, sampled at `pixel_m` (re-drawn on every call).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a zero or non-finite direction, a turn outside `[0,
    /// 360]` degrees, or a non-positive pixel.
    pub fn new(toward_sensor: [f64; 3], max_turn_deg: [f64; 3], pixel_m: Scalar) -> Result<Self> {
        let v = Vector3::from(toward_sensor);
        let toward_sensor = Unit::try_new(v, 1e-12)
            .filter(|u| u.iter().all(|c| c.is_finite()))
            .ok_or_else(|| {
                invalid(
                    "virtual_view.toward_sensor",
                    format!("{toward_sensor:?}"),
                    "must be a non-zero, finite direction",
                )
            })?;
        let turn = Random3AxisRotation::new(max_turn_deg).map_err(|e| match e {
            Error::InvalidConfig { field, value, reason } => Error::InvalidConfig {
                field: format!("virtual_view.{}", field.replace("max_angle_deg", "max_turn_deg")),
                value,
                reason,
            },
            other => other,
        })?;
        pixel_m.validate("virtual_view.pixel_m", ValidRange::POSITIVE)?;
        Ok(Self { toward_sensor, turn, pixel_m })
    }

    /// The rows kept for a view along `toward_sensor` at `pixel_m` (no randomness).
    fn visible_rows(
        cloud: &TrackedCloud,
        toward_sensor: &Unit<Vector3<f64>>,
        pixel_m: f64,
    ) -> Vec<u32> {
        let d = toward_sensor.into_inner();
        // Any vector not parallel to `d` gives the image plane's basis.
        let helper = if d.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let u = d.cross(&helper).normalize();
        let v = d.cross(&u);
        let mut nearest: HashMap<(i64, i64), (u32, f64)> = HashMap::new();
        for (row, p) in cloud.cloud().positions().iter().enumerate() {
            let p = p.coords.cast::<f64>();
            let pixel =
                ((p.dot(&u) / pixel_m).floor() as i64, (p.dot(&v) / pixel_m).floor() as i64);
            let height = p.dot(&d);
            nearest
                .entry(pixel)
                .and_modify(|best| {
                    if height > best.1 {
                        *best = (row as u32, height);
                    }
                })
                .or_insert((row as u32, height));
        }
        let mut rows: Vec<u32> = nearest.into_values().map(|(row, _)| row).collect();
        rows.sort_unstable();
        rows
    }
}

impl Transform for VirtualView {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        non_empty(&cloud, "VirtualView")?;
        let turned =
            Unit::new_normalize(self.turn.draw_matrix(rng) * self.toward_sensor.into_inner());
        let pixel_m = self.pixel_m.sample(rng);
        let rows = Self::visible_rows(&cloud, &turned, pixel_m);
        cloud.select(&rows)
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::PointCloud;
    use nalgebra::Point3;
    use rand::{Rng as _, SeedableRng as _};

    use super::*;

    /// `n` points uniform on the square `[0, 1)²` at height `z`.
    fn square(n: usize, z: f32, seed: u64) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| Point3::new(rng.random(), rng.random(), z)).collect()
    }

    fn tracked(points: Vec<Point3<f32>>) -> TrackedCloud {
        TrackedCloud::new(PointCloud::new(points)).unwrap()
    }

    #[test]
    fn a_turned_view_keeps_the_cosine_of_a_head_on_one() {
        let plane = tracked(square(200_000, 0.0, 1));
        let head_on = VirtualView::new([0.0, 0.0, 1.0], [0.0; 3], Scalar::Fixed(0.01)).unwrap();
        let kept = head_on.apply(plane.clone(), &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        // 100 × 100 pixels, each hit by ~20 points: every one keeps exactly one.
        assert!((9_990..=10_000 + 200).contains(&kept.len()), "head-on kept {}", kept.len());
        let turned = Unit::new_normalize(Vector3::new(
            60f64.to_radians().sin(),
            0.0,
            60f64.to_radians().cos(),
        ));
        let oblique = VirtualView::visible_rows(&plane, &turned, 0.01);
        let ratio = oblique.len() as f64 / kept.len() as f64;
        assert!((ratio - 0.5).abs() < 0.02, "cos 60° = 0.5, kept {ratio}");
        assert!(oblique.windows(2).all(|w| w[0] < w[1]), "rows stay in input order");
        // The random turn draws inside its range: at most 60° about y keeps 50–100 %.
        let random =
            VirtualView::new([0.0, 0.0, 1.0], [0.0, 60.0, 0.0], Scalar::Fixed(0.01)).unwrap();
        for seed in 0..8 {
            let n =
                random.apply(plane.clone(), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap().len();
            assert!((4_900..=10_200).contains(&n), "seed {seed}: {n}");
        }
    }

    #[test]
    fn a_surface_hides_the_one_behind_it_and_ids_follow() {
        // Two parallel squares 0.5 apart; the one at z = 0.5 faces a sensor above.
        let mut points = square(20_000, 0.0, 3);
        points.extend(square(20_000, 0.5, 4));
        let cloud = tracked(points);
        let from_above = VirtualView::new([0.0, 0.0, 2.0], [0.0; 3], Scalar::Fixed(0.05)).unwrap();
        let seen = from_above.apply(cloud.clone(), &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        assert_eq!(seen.len(), 400, "20 × 20 pixels, ~50 front points each");
        assert!(seen.cloud().positions().iter().all(|p| p.z == 0.5));
        assert!(
            seen.ids().iter().all(|&id| id >= 20_000),
            "ids name the front square's base points"
        );
        let from_below = VirtualView::new([0.0, 0.0, -1.0], [0.0; 3], Scalar::Fixed(0.05)).unwrap();
        let seen = from_below.apply(cloud, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        assert!(seen.cloud().positions().iter().all(|p| p.z == 0.0));
    }

    #[test]
    fn the_same_seed_gives_the_same_view() {
        let mut points = square(5_000, 0.0, 6);
        points.extend(square(5_000, 0.3, 7).into_iter().map(|p| Point3::new(p.x, p.z, p.y)));
        let cloud = tracked(points);
        let view =
            VirtualView::new([0.0, 0.0, 1.0], [20.0, 90.0, 0.0], Scalar::uniform(0.02, 0.04))
                .unwrap();
        let a = view.apply(cloud.clone(), &mut ChaCha8Rng::seed_from_u64(8)).unwrap();
        let b = view.apply(cloud.clone(), &mut ChaCha8Rng::seed_from_u64(8)).unwrap();
        let c = view.apply(cloud, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(a.ids(), b.ids());
        assert_ne!(a.ids(), c.ids());
    }

    #[test]
    fn bad_parameters_and_an_empty_cloud_are_errors() {
        let field = |r: Result<VirtualView>| match r {
            Err(Error::InvalidConfig { field, .. }) => field,
            other => panic!("expected InvalidConfig, got {other:?}"),
        };
        assert_eq!(
            field(VirtualView::new([0.0; 3], [0.0; 3], Scalar::Fixed(0.1))),
            "virtual_view.toward_sensor"
        );
        assert_eq!(
            field(VirtualView::new([f64::NAN, 0.0, 1.0], [0.0; 3], Scalar::Fixed(0.1))),
            "virtual_view.toward_sensor"
        );
        assert_eq!(
            field(VirtualView::new([0.0, 0.0, 1.0], [0.0, 400.0, 0.0], Scalar::Fixed(0.1))),
            "virtual_view.max_turn_deg[1]"
        );
        assert_eq!(
            field(VirtualView::new([0.0, 0.0, 1.0], [0.0; 3], Scalar::Fixed(0.0))),
            "virtual_view.pixel_m"
        );
        let view = VirtualView::new([0.0, 0.0, 1.0], [0.0; 3], Scalar::Fixed(0.1)).unwrap();
        let empty = tracked(vec![]);
        assert!(matches!(
            view.apply(empty, &mut ChaCha8Rng::seed_from_u64(0)),
            Err(Error::EmptyCloud { .. })
        ));
    }
}
