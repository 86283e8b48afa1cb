//! Free space seen from a sensor: a range image of a cloud from its viewpoint, and the test of
//! whether other points lie where that sensor saw through.
//!
//! A depth sensor that recorded a surface at range `r` along a ray saw empty space along that
//! ray up to `r`. A point another scan puts on that ray, well in front of the surface, says
//! that something stood where this sensor saw nothing: under a wrong alignment of two scans
//! many points do, under the true one only noise and the sensor's own motion make a few.
//! Directions with no recorded point (outside the field of view, cropped away, absorbed) are
//! unknown and never count against a point.
//!
//! The image is a cube map (six gnomonic faces about the viewpoint), so that no direction is
//! a pole: a sensor's optical axis is usually a coordinate axis of its frame.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::{Error, Result};

/// The nearest recorded range of a cloud per direction, seen from its sensor position.
#[derive(Debug, Clone)]
pub struct RangeImage {
    viewpoint: Point3<f64>,
    /// Pixels along a cube face's edge.
    side: usize,
    /// Per pixel (face-major, then row, then column), the smallest range over the pixel and
    /// its 8 neighbours on the face that recorded a point; `f32::INFINITY` where the pixel
    /// itself recorded none.
    free_up_to_m: Vec<f32>,
}

/// How many of a set of points fell on directions a [`RangeImage`] recorded, and how many of
/// those lie in the space it saw through.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FreeSpaceCount {
    /// Points on a direction the image recorded a point on.
    pub seen: usize,
    /// Of those, points nearer the viewpoint than the recorded surface by more than the
    /// margin.
    pub in_free_space: usize,
    /// Of those, points within the margin of the recorded surface.
    pub on_surface: usize,
}

impl FreeSpaceCount {
    /// `in_free_space / seen` (0 when no point was seen).
    pub fn fraction(&self) -> f64 {
        if self.seen == 0 { 0.0 } else { self.in_free_space as f64 / self.seen as f64 }
    }
}

impl RangeImage {
    /// The range image of `points` (in the frame of `viewpoint`) with pixels of about
    /// `pixel_rad` radians at a cube face's centre (smaller towards its edges).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `pixel_rad` is not in (0, 1] or the viewpoint is not
    /// finite; [`Error::TooFewPoints`] if no point is away from the viewpoint.
    pub fn new(points: &[Point3<f32>], viewpoint: Point3<f64>, pixel_rad: f64) -> Result<Self> {
        if !(pixel_rad > 0.0 && pixel_rad <= 1.0) {
            return Err(Error::InvalidParameter {
                op: "range image",
                name: "pixel_rad",
                value: pixel_rad.to_string(),
                reason: "must be in (0, 1] radians",
            });
        }
        if !viewpoint.coords.iter().all(|c| c.is_finite()) {
            return Err(Error::InvalidParameter {
                op: "range image",
                name: "viewpoint",
                value: format!("{viewpoint:?}"),
                reason: "must be finite",
            });
        }
        // Gnomonic face coordinates span [-1, 1]: at the centre one unit is one radian.
        let side = (2.0 / pixel_rad).ceil() as usize;
        let mut nearest_m = vec![f32::INFINITY; 6 * side * side];
        let mut recorded = 0usize;
        for p in points {
            let ray = p.cast::<f64>() - viewpoint;
            if let Some(pixel) = pixel_of(&ray, side) {
                let range_m = ray.norm() as f32;
                let slot = &mut nearest_m[pixel];
                *slot = slot.min(range_m);
                recorded += 1;
            }
        }
        if recorded == 0 {
            return Err(Error::TooFewPoints { op: "range image", needed: 1, got: 0 });
        }
        // A point at a depth edge falls in either of two pixels; the neighbourhood's
        // minimum keeps a foreground edge from reading as seen-through background.
        let mut free_up_to_m = vec![f32::INFINITY; nearest_m.len()];
        for face in 0..6 {
            for row in 0..side {
                for col in 0..side {
                    let at = (face * side + row) * side + col;
                    if nearest_m[at].is_infinite() {
                        continue;
                    }
                    let mut nearest = f32::INFINITY;
                    for r in row.saturating_sub(1)..=(row + 1).min(side - 1) {
                        for c in col.saturating_sub(1)..=(col + 1).min(side - 1) {
                            nearest = nearest.min(nearest_m[(face * side + r) * side + c]);
                        }
                    }
                    free_up_to_m[at] = nearest;
                }
            }
        }
        Ok(Self { viewpoint, side, free_up_to_m })
    }

    /// The sensor position the image is seen from.
    pub fn viewpoint(&self) -> Point3<f64> {
        self.viewpoint
    }

    /// Counts `points`, each moved by `t_image_from_points` into the image's frame, that fall
    /// on a recorded direction, those of them nearer than the recorded surface by more than
    /// `margin_m`, and those within `margin_m` of it.
    pub fn count_in_free_space(
        &self,
        points: &[Point3<f32>],
        t_image_from_points: &Isometry3<f64>,
        margin_m: f64,
    ) -> FreeSpaceCount {
        let mut count = FreeSpaceCount::default();
        for p in points {
            let ray = t_image_from_points * p.cast::<f64>() - self.viewpoint;
            let Some(pixel) = pixel_of(&ray, self.side) else { continue };
            let free_up_to_m = f64::from(self.free_up_to_m[pixel]);
            if free_up_to_m.is_infinite() {
                continue;
            }
            count.seen += 1;
            let range_m = ray.norm();
            if range_m < free_up_to_m - margin_m {
                count.in_free_space += 1;
            } else if range_m <= free_up_to_m + margin_m {
                count.on_surface += 1;
            }
        }
        count
    }
}

/// The cube-map pixel of direction `ray`; `None` for a zero or non-finite ray.
fn pixel_of(ray: &Vector3<f64>, side: usize) -> Option<usize> {
    if !ray.iter().all(|c| c.is_finite()) {
        return None;
    }
    let (ax, ay, az) = (ray.x.abs(), ray.y.abs(), ray.z.abs());
    let major = ax.max(ay).max(az);
    if major <= 0.0 {
        return None;
    }
    // Faces: ±x, ±y, ±z; (u, v) the other two coordinates over the major one.
    let (face, u, v) = if ax >= ay && ax >= az {
        (usize::from(ray.x < 0.0), ray.y / ax, ray.z / ax)
    } else if ay >= az {
        (2 + usize::from(ray.y < 0.0), ray.x / ay, ray.z / ay)
    } else {
        (4 + usize::from(ray.z < 0.0), ray.x / az, ray.y / az)
    };
    let index = |w: f64| (((w + 1.0) * 0.5 * side as f64) as usize).min(side - 1);
    Some((face * side + index(v)) * side + index(u))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall of points at z = `z_m` spanning ±1 m, seen from the origin.
    fn wall(z_m: f32) -> Vec<Point3<f32>> {
        let mut points = Vec::new();
        for i in -50..=50 {
            for j in -50..=50 {
                points.push(Point3::new(i as f32 * 0.02, j as f32 * 0.02, z_m));
            }
        }
        points
    }

    #[test]
    fn points_in_front_of_a_seen_wall_are_in_free_space_and_behind_it_are_not() {
        let image = RangeImage::new(&wall(3.0), Point3::origin(), 0.01).unwrap();
        let id = Isometry3::identity();
        let in_front: Vec<_> = (0..10).map(|i| Point3::new(0.05 * i as f32, 0.0, 2.0)).collect();
        let behind: Vec<_> = (0..10).map(|i| Point3::new(0.05 * i as f32, 0.0, 4.0)).collect();
        let on_it: Vec<_> = (0..10).map(|i| Point3::new(0.05 * i as f32, 0.0, 3.01)).collect();
        assert_eq!(
            image.count_in_free_space(&in_front, &id, 0.1),
            FreeSpaceCount { seen: 10, in_free_space: 10, on_surface: 0 }
        );
        assert_eq!(
            image.count_in_free_space(&behind, &id, 0.1),
            FreeSpaceCount { seen: 10, in_free_space: 0, on_surface: 0 }
        );
        assert_eq!(
            image.count_in_free_space(&on_it, &id, 0.1),
            FreeSpaceCount { seen: 10, in_free_space: 0, on_surface: 10 }
        );
    }

    #[test]
    fn directions_the_sensor_recorded_nothing_on_are_unknown() {
        let image = RangeImage::new(&wall(3.0), Point3::origin(), 0.01).unwrap();
        // Beside the wall, and behind the sensor.
        let elsewhere = [Point3::new(5.0f32, 0.0, 1.0), Point3::new(0.0, 0.0, -1.0)];
        let count = image.count_in_free_space(&elsewhere, &Isometry3::identity(), 0.1);
        assert_eq!(count, FreeSpaceCount::default());
        assert_eq!(count.fraction(), 0.0);
    }

    #[test]
    fn the_transform_and_the_viewpoint_are_applied() {
        // The wall seen from (0, 0, 1): 2 m away. A point at z = 2 is 1 m in front of it; moved
        // by +1.5 m in z it lies behind it.
        let image = RangeImage::new(&wall(3.0), Point3::new(0.0, 0.0, 1.0), 0.01).unwrap();
        let point = [Point3::new(0.0f32, 0.0, 2.0)];
        let id = Isometry3::identity();
        assert_eq!(image.count_in_free_space(&point, &id, 0.1).in_free_space, 1);
        let moved = Isometry3::translation(0.0, 0.0, 1.5);
        assert_eq!(image.count_in_free_space(&point, &moved, 0.1).in_free_space, 0);
    }

    #[test]
    fn a_foreground_edge_is_not_read_as_seen_through() {
        // A near object's edge pixel sits next to background pixels: a point of the object
        // projected a pixel past the recorded edge is not counted as in free space.
        let mut points = wall(3.0);
        points.extend((0..20).map(|j| Point3::new(0.0f32, j as f32 * 0.01, 1.0)));
        let image = RangeImage::new(&points, Point3::origin(), 0.01).unwrap();
        let beside_edge = [Point3::new(0.012f32, 0.05, 1.0)];
        let count = image.count_in_free_space(&beside_edge, &Isometry3::identity(), 0.1);
        assert_eq!(count, FreeSpaceCount { seen: 1, in_free_space: 0, on_surface: 1 });
    }

    #[test]
    fn bad_parameters_are_errors() {
        let points = wall(3.0);
        assert!(RangeImage::new(&points, Point3::origin(), 0.0).is_err());
        assert!(RangeImage::new(&points, Point3::origin(), f64::NAN).is_err());
        assert!(RangeImage::new(&points, Point3::new(f64::NAN, 0.0, 0.0), 0.01).is_err());
        assert!(RangeImage::new(&[Point3::origin()], Point3::origin(), 0.01).is_err());
        assert!(RangeImage::new(&[], Point3::origin(), 0.01).is_err());
        // A non-finite point is no recorded direction.
        assert!(
            RangeImage::new(&[Point3::new(f32::NAN, 1.0, 0.0)], Point3::origin(), 0.01).is_err()
        );
    }
}
