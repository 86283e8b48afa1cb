//! Surface normals by principal component analysis of each point's neighbourhood.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::neighbors::KdTree3;

/// How the sign of each normal is chosen; PCA alone leaves it arbitrary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalOrientation {
    /// Every normal points towards this point (the sensor position in the cloud's frame).
    TowardsViewpoint(Point3<f32>),
    /// Every normal points towards the cloud's centroid. Unlike a fixed viewpoint this moves
    /// with the cloud, so two scans related by any rigid motion get consistently oriented
    /// normals: the default for registration.
    TowardsCentroid,
}

/// Parameters of [`estimate_normals`]: the neighbourhood is the `max_neighbors` nearest points
/// within `radius_m` (Open3D's hybrid search).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalConfig {
    /// Search radius, metres.
    pub radius_m: f32,
    /// Largest neighbourhood.
    pub max_neighbors: usize,
    /// Sign convention.
    pub orientation: NormalOrientation,
}

impl NormalConfig {
    /// Open3D's registration recipe: radius 2 voxels, 30 neighbours, oriented to the centroid.
    pub fn for_voxel(voxel_m: f32) -> Self {
        Self {
            radius_m: 2.0 * voxel_m,
            max_neighbors: 30,
            orientation: NormalOrientation::TowardsCentroid,
        }
    }
}

/// Unit normals for every point of `cloud`, using `tree` (built on the same cloud).
///
/// A point with fewer than three neighbours gets the normal `+z` rotated into the orientation
/// convention: there is no surface to fit, and a finite value keeps FPFH defined.
///
/// # Errors
/// [`Error::InvalidParameter`] for a non-positive radius or neighbour count,
/// [`Error::LengthMismatch`] if `tree` was built on another cloud.
pub fn estimate_normals(
    cloud: &PointCloud,
    tree: &KdTree3,
    config: &NormalConfig,
) -> Result<Vec<Vector3<f32>>> {
    if !(config.radius_m.is_finite() && config.radius_m > 0.0) || config.max_neighbors == 0 {
        return Err(Error::InvalidParameter {
            op: "estimate_normals",
            name: "radius_m / max_neighbors",
            value: format!("{} / {}", config.radius_m, config.max_neighbors),
            reason: "must be positive",
        });
    }
    if tree.len() != cloud.len() {
        return Err(Error::LengthMismatch {
            op: "estimate_normals",
            what: "tree",
            got: tree.len(),
            expected: cloud.len(),
        });
    }
    let centroid = cloud.centroid().map(|c| c.cast::<f32>()).unwrap_or_else(Point3::origin);
    let viewpoint = match config.orientation {
        NormalOrientation::TowardsViewpoint(v) => v,
        NormalOrientation::TowardsCentroid => centroid,
    };
    let positions = cloud.positions();
    Ok(positions
        .par_iter()
        .map(|p| {
            let neighbors = tree.nearest_k_within(p, config.max_neighbors, config.radius_m);
            let n = if neighbors.len() < 3 {
                Vector3::z()
            } else {
                pca_normal(neighbors.iter().map(|nb| &positions[nb.index as usize]))
            };
            if n.dot(&(viewpoint - p)) < 0.0 { -n } else { n }
        })
        .collect())
}

/// The eigenvector of the smallest eigenvalue of the neighbourhood covariance.
fn pca_normal<'a>(points: impl Iterator<Item = &'a Point3<f32>> + Clone) -> Vector3<f32> {
    // Centre on the first point before accumulating: world coordinates can be large and the
    // covariance is a difference of big numbers otherwise.
    let mut it = points.clone();
    let Some(origin) = it.next().map(|p| p.cast::<f64>()) else {
        return Vector3::z();
    };
    let (mut sum, mut outer, mut count) = (Vector3::<f64>::zeros(), Matrix3::<f64>::zeros(), 0.0);
    for p in points {
        let d = p.cast::<f64>() - origin;
        sum += d;
        outer += d * d.transpose();
        count += 1.0;
    }
    let mean = sum / count;
    let cov = outer / count - mean * mean.transpose();
    let eig = SymmetricEigen::new(cov);
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::INFINITY), |best, (k, &v)| if v < best.1 { (k, v) } else { best });
    let n = eig.eigenvectors.column(k).into_owned().cast::<f32>();
    n.try_normalize(1e-12).unwrap_or_else(Vector3::z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane_grid() -> PointCloud {
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let (x, y) = (i as f32 * 0.01, j as f32 * 0.01);
                // The plane z = 0.2 x + 0.1 y.
                pts.push(Point3::new(x, y, 0.2 * x + 0.1 * y));
            }
        }
        PointCloud::new(pts)
    }

    #[test]
    fn plane_normals_are_perpendicular_and_oriented() {
        let c = plane_grid();
        let tree = KdTree3::new(c.positions()).unwrap();
        let cfg = NormalConfig {
            radius_m: 0.03,
            max_neighbors: 30,
            orientation: NormalOrientation::TowardsViewpoint(Point3::new(0.0, 0.0, 10.0)),
        };
        let normals = estimate_normals(&c, &tree, &cfg).unwrap();
        let truth = Vector3::new(-0.2f32, -0.1, 1.0).normalize();
        for n in &normals {
            assert!(n.dot(&truth) > 0.999, "normal {n:?}");
        }
        let below = NormalConfig {
            orientation: NormalOrientation::TowardsViewpoint(Point3::new(0.0, 0.0, -10.0)),
            ..cfg
        };
        let flipped = estimate_normals(&c, &tree, &below).unwrap();
        assert!(flipped.iter().all(|n| n.dot(&truth) < -0.999));
    }

    #[test]
    fn sphere_normals_point_to_the_centroid() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..80 {
                let th = std::f32::consts::PI * (i as f32 + 0.5) / 40.0;
                let ph = 2.0 * std::f32::consts::PI * j as f32 / 80.0;
                pts.push(Point3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
            }
        }
        let c = PointCloud::new(pts);
        let tree = KdTree3::new(c.positions()).unwrap();
        let normals = estimate_normals(&c, &tree, &NormalConfig::for_voxel(0.05)).unwrap();
        for (p, n) in c.positions().iter().zip(&normals) {
            assert!(n.dot(&(-p.coords)) > 0.99);
        }
    }

    #[test]
    fn rejects_bad_config_and_foreign_tree() {
        let c = plane_grid();
        let tree = KdTree3::new(&c.positions()[..10]).unwrap();
        assert!(estimate_normals(&c, &tree, &NormalConfig::for_voxel(0.01)).is_err());
        let tree = KdTree3::new(c.positions()).unwrap();
        let bad = NormalConfig { radius_m: -1.0, ..NormalConfig::for_voxel(0.01) };
        assert!(estimate_normals(&c, &tree, &bad).is_err());
    }
}
