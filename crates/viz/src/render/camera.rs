//! An orthographic camera fitted to the clouds' principal axes.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Orthographic view: image x along `right`, image y (down) along `-up`, looking along
/// `-toward_viewer`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Camera {
    center: Point3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    toward_viewer: Vector3<f64>,
    px_per_m: f64,
    width_px: u32,
    height_px: u32,
}

/// A projected point: pixel coordinates and depth towards the viewer (larger is nearer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Projected {
    pub(crate) x_px: f64,
    pub(crate) y_px: f64,
    pub(crate) nearness_m: f64,
}

impl Camera {
    /// A camera whose image plane spans the two largest principal axes of `points` and that
    /// looks along the smallest, from the side of `viewpoint` (the sensor, for scans in their
    /// sensor frame), scaled so that 99 % of `framed` (which should include `points`) fits in
    /// 90 % of the image. `None` for fewer than 3 points.
    pub(crate) fn fit(
        points: &[Point3<f64>],
        framed: &[Point3<f64>],
        viewpoint: &Point3<f64>,
        width_px: u32,
        height_px: u32,
    ) -> Option<Self> {
        if points.len() < 3 {
            return None;
        }
        let n = points.len() as f64;
        let center = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
        let cov = points.iter().fold(Matrix3::zeros(), |acc, p| {
            let d = p - center;
            acc + d * d.transpose()
        }) / n;
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let right = eig.eigenvectors.column(order[0]).into_owned();
        let mut up = eig.eigenvectors.column(order[1]).into_owned();
        let mut toward_viewer = right.cross(&up);
        if toward_viewer.dot(&(viewpoint - center)) < 0.0 {
            // Look from the sensor's side; flipping `up` keeps the frame right-handed.
            toward_viewer = -toward_viewer;
            up = -up;
        }
        let mut cam = Self { center, right, up, toward_viewer, px_per_m: 1.0, width_px, height_px };
        if framed.is_empty() {
            return None;
        }
        let extent = |axis: &Vector3<f64>| {
            let mut v: Vec<f64> = framed.iter().map(|p| (p - center).dot(axis).abs()).collect();
            let k = ((v.len() as f64 * 0.99) as usize).min(v.len() - 1);
            *v.select_nth_unstable_by(k, f64::total_cmp).1
        };
        let (half_w, half_h) = (extent(&cam.right).max(1e-9), extent(&cam.up).max(1e-9));
        cam.px_per_m = 0.45 * (f64::from(width_px) / half_w).min(f64::from(height_px) / half_h);
        Some(cam)
    }

    /// Where `p` lands on the image.
    pub(crate) fn project(&self, p: &Point3<f64>) -> Projected {
        let d = p - self.center;
        Projected {
            x_px: f64::from(self.width_px) / 2.0 + d.dot(&self.right) * self.px_per_m,
            y_px: f64::from(self.height_px) / 2.0 - d.dot(&self.up) * self.px_per_m,
            nearness_m: d.dot(&self.toward_viewer),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn looks_along_the_thin_axis_from_the_viewpoint() {
        // A 4 × 2 × 0.1 slab: the image spans x and y, the view is along z from +z.
        let mut pts = Vec::new();
        for i in 0..41 {
            for j in 0..21 {
                for k in 0..2 {
                    pts.push(Point3::new(
                        i as f64 * 0.1 - 2.0,
                        j as f64 * 0.1 - 1.0,
                        k as f64 * 0.1,
                    ));
                }
            }
        }
        let cam = Camera::fit(&pts, &pts, &Point3::new(0.0, 0.0, 10.0), 200, 100).unwrap();
        let near = cam.project(&Point3::new(0.0, 0.0, 0.1));
        let far = cam.project(&Point3::new(0.0, 0.0, 0.0));
        assert!(near.nearness_m > far.nearness_m, "the +z side faces the viewer");
        let a = cam.project(&Point3::new(-2.0, 0.0, 0.05));
        let b = cam.project(&Point3::new(2.0, 0.0, 0.05));
        assert!((b.x_px - a.x_px).abs() > 150.0, "the long axis spans the image width");
        assert!(a.x_px >= 0.0 && b.x_px <= 200.0 && a.x_px.min(b.x_px) >= 0.0);
        assert!(Camera::fit(&pts[..2], &pts, &Point3::origin(), 10, 10).is_none());
    }
}
