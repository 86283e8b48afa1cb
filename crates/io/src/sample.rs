//! Uniform random sampling of a mesh surface (synthetic training clouds from meshes).

use msreg_geometry::{Error as GeometryError, PointCloud};
use nalgebra::{Point3, Vector3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::mesh::{TriangleMesh, triangle_area};

/// `n_points` points drawn uniformly (by area) from the surface of `mesh`, each with the unit
/// normal of its triangle (orientation from the triangle's winding).
///
/// Triangles are picked from a cumulative area table by binary search, and points within a
/// triangle with the square-root barycentric map `(1 − √r₁, √r₁ (1 − r₂), √r₁ r₂)`, which is
/// uniform over the triangle. The same `seed` gives the same cloud on every platform
/// (`ChaCha8`). Zero-area triangles are never picked.
///
/// # Errors
/// [`crate::Error::Geometry`] ([`GeometryError::InvalidParameter`]) if `n_points` is 0 or
/// the mesh has zero (or non-finite) total area.
pub fn sample_surface(mesh: &TriangleMesh, n_points: usize, seed: u64) -> Result<PointCloud> {
    if n_points == 0 {
        return Err(GeometryError::InvalidParameter {
            op: "sample_surface",
            name: "n_points",
            value: "0".to_owned(),
            reason: "must be at least 1",
        }
        .into());
    }
    let triangles: Vec<[Point3<f32>; 3]> =
        (0..mesh.triangles().len()).filter_map(|i| mesh.triangle(i)).collect();
    let mut cumulative_area = Vec::with_capacity(triangles.len());
    let mut total = 0.0f64;
    // Where `r · total` rounds up to `total` itself, the last triangle with area is picked.
    let mut last_with_area = 0;
    for (i, t) in triangles.iter().enumerate() {
        let area = triangle_area(t);
        if area > 0.0 {
            last_with_area = i;
        }
        total += area;
        cumulative_area.push(total);
    }
    if !(total > 0.0 && total.is_finite()) {
        return Err(GeometryError::InvalidParameter {
            op: "sample_surface",
            name: "mesh",
            value: format!("total area {total}"),
            reason: "the surface must have a positive, finite area",
        }
        .into());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut positions = Vec::with_capacity(n_points);
    let mut normals = Vec::with_capacity(n_points);
    for _ in 0..n_points {
        let target = rng.random::<f64>() * total;
        let mut k = cumulative_area.partition_point(|&c| c <= target);
        if k >= triangles.len() {
            k = last_with_area;
        }
        let Some(tri) = triangles.get(k) else {
            continue;
        };
        let [a, b, c] = tri.map(|p| p.coords.cast::<f64>());
        let s = rng.random::<f64>().sqrt();
        let r2 = rng.random::<f64>();
        let p = a * (1.0 - s) + b * (s * (1.0 - r2)) + c * (s * r2);
        // Rounding can push a point a hair outside its triangle; clamp to the triangle's box
        // so that samples provably stay within the mesh bounds.
        let lo = a.inf(&b).inf(&c);
        let hi = a.sup(&b).sup(&c);
        let p = p.sup(&lo).inf(&hi);
        let n = (b - a).cross(&(c - a)).normalize();
        positions.push(Point3::from(p.cast::<f32>()));
        normals.push(Vector3::from(n.cast::<f32>()));
    }
    Ok(PointCloud::new(positions).with_normals(normals)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square_and_tall_sliver() -> TriangleMesh {
        TriangleMesh::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(5.0, 5.0, 5.0),
            ],
            // A degenerate triangle first, then the square (area 1).
            vec![[0, 0, 4], [0, 1, 2], [0, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn samples_are_seeded_on_the_surface_with_face_normals() {
        let mesh = unit_square_and_tall_sliver();
        let a = sample_surface(&mesh, 2000, 7).unwrap();
        let b = sample_surface(&mesh, 2000, 7).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, sample_surface(&mesh, 2000, 8).unwrap());
        assert_eq!(a.len(), 2000);
        for (p, n) in a.positions().iter().zip(a.normals().unwrap()) {
            assert!(p.z == 0.0 && (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y));
            assert!((n - Vector3::z()).norm() < 1e-6);
        }
        // Uniform by area: each half of the square gets about half the points.
        let below = a.positions().iter().filter(|p| p.x > p.y).count();
        assert!((900..1100).contains(&below), "{below}");
    }

    #[test]
    fn rejects_zero_area_and_zero_points() {
        let flat = TriangleMesh::new(
            vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let err = sample_surface(&flat, 10, 0).unwrap_err();
        assert!(err.to_string().contains("total area 0"), "{err}");
        assert!(sample_surface(&unit_square_and_tall_sliver(), 0, 0).is_err());
    }
}
