//! Procedural shapes for pre-training: unions of randomly sized, oriented and placed
//! primitives (boxes, ellipsoids, cylinders, cones, tori), so that a pre-training set can
//! hold thousands of distinct shapes without a download.

use std::f64::consts::TAU;

use msreg_geometry::synthetic::random_rotation;
use msreg_io::TriangleMesh;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;

/// Segments around a circle; 24 keeps curved surfaces smooth at the 2 cm grid of a unit
/// shape.
const SEGMENTS: u32 = 24;

/// Shape `seed`: 1 to 4 primitives, deterministic in `seed`. Not normalised.
///
/// # Errors
/// Never in practice ([`TriangleMesh::new`] checks indices, which are built in range).
pub fn procedural_shape(seed: u64) -> Result<TriangleMesh> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut mesh = MeshBuilder::default();
    let parts = rng.random_range(1..=4);
    for _ in 0..parts {
        let pose = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
            ),
            random_rotation(&mut rng),
        );
        let mut size = || rng.random_range(0.1..0.6);
        let dims = Vector3::new(size(), size(), size());
        let kind = rng.random_range(0..5);
        match kind {
            0 => mesh.cuboid(&pose, &dims),
            1 => mesh.revolved(&pose, &ellipsoid_profile(dims.z), dims.x, dims.y),
            2 => mesh.revolved(
                &pose,
                &[(0.0, -dims.z), (1.0, -dims.z), (1.0, dims.z), (0.0, dims.z)],
                dims.x,
                dims.y,
            ),
            3 => mesh.revolved(
                &pose,
                &[(0.0, -dims.z), (1.0, -dims.z), (0.0, dims.z)],
                dims.x,
                dims.y,
            ),
            _ => mesh.torus(&pose, dims.x.max(dims.y), dims.z.min(dims.x.max(dims.y)) * 0.4),
        }
    }
    Ok(TriangleMesh::new(mesh.vertices, mesh.triangles)?)
}

/// `(radius factor, z)` of an ellipsoid's meridian, pole to pole.
fn ellipsoid_profile(half_height: f64) -> Vec<(f64, f64)> {
    (0..=12)
        .map(|k| {
            let phi = std::f64::consts::PI * f64::from(k) / 12.0;
            (phi.sin(), -half_height * phi.cos())
        })
        .collect()
}

#[derive(Default)]
struct MeshBuilder {
    vertices: Vec<Point3<f32>>,
    triangles: Vec<[u32; 3]>,
}

impl MeshBuilder {
    fn push(&mut self, pose: &Isometry3<f64>, p: Point3<f64>) -> u32 {
        self.vertices.push((pose * p).cast::<f32>());
        (self.vertices.len() - 1) as u32
    }

    fn cuboid(&mut self, pose: &Isometry3<f64>, half: &Vector3<f64>) {
        let base = self.vertices.len() as u32;
        for k in 0..8u32 {
            let s = |bit: u32| if k & bit == 0 { -1.0 } else { 1.0 };
            self.push(pose, Point3::new(s(1) * half.x, s(2) * half.y, s(4) * half.z));
        }
        // Each face as two triangles, wound outwards.
        const QUADS: [[u32; 4]; 6] =
            [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        for q in QUADS {
            self.triangles.push([base + q[0], base + q[1], base + q[2]]);
            self.triangles.push([base + q[0], base + q[2], base + q[3]]);
        }
    }

    /// A surface of revolution about z of `profile` (radius factor, z), elliptical with
    /// semi-axes `rx`, `ry`.
    fn revolved(&mut self, pose: &Isometry3<f64>, profile: &[(f64, f64)], rx: f64, ry: f64) {
        let base = self.vertices.len() as u32;
        for &(r, z) in profile {
            for s in 0..SEGMENTS {
                let a = TAU * f64::from(s) / f64::from(SEGMENTS);
                self.push(pose, Point3::new(r * rx * a.cos(), r * ry * a.sin(), z));
            }
        }
        let ring = |k: usize, s: u32| base + k as u32 * SEGMENTS + s % SEGMENTS;
        for k in 0..profile.len().saturating_sub(1) {
            for s in 0..SEGMENTS {
                let (a, b, c, d) = (ring(k, s), ring(k, s + 1), ring(k + 1, s + 1), ring(k + 1, s));
                self.triangles.push([a, b, c]);
                self.triangles.push([a, c, d]);
            }
        }
    }

    fn torus(&mut self, pose: &Isometry3<f64>, major: f64, minor: f64) {
        let base = self.vertices.len() as u32;
        let tube = SEGMENTS / 2;
        for s in 0..SEGMENTS {
            let a = TAU * f64::from(s) / f64::from(SEGMENTS);
            for t in 0..tube {
                let b = TAU * f64::from(t) / f64::from(tube);
                let r = major + minor * b.cos();
                self.push(pose, Point3::new(r * a.cos(), r * a.sin(), minor * b.sin()));
            }
        }
        let at = |s: u32, t: u32| base + (s % SEGMENTS) * tube + t % tube;
        for s in 0..SEGMENTS {
            for t in 0..tube {
                let (a, b, c, d) = (at(s, t), at(s + 1, t), at(s + 1, t + 1), at(s, t + 1));
                self.triangles.push([a, b, c]);
                self.triangles.push([a, c, d]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use msreg_io::sample_surface;

    use super::*;

    #[test]
    fn shapes_are_deterministic_distinct_and_bounded() {
        let a = procedural_shape(1).unwrap();
        assert_eq!(a, procedural_shape(1).unwrap());
        let areas: Vec<f64> =
            (0..50).map(|s| procedural_shape(s).unwrap().surface_area()).collect();
        let mut sorted = areas.clone();
        sorted.sort_by(f64::total_cmp);
        sorted.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
        assert_eq!(sorted.len(), 50, "two seeds gave the same shape");
        assert!(areas.iter().all(|&x| x > 0.01 && x.is_finite()));
        let cloud = sample_surface(&procedural_shape(7).unwrap(), 2000, 1).unwrap();
        let (lo, hi) = cloud.bounding_box().unwrap();
        assert!(lo.iter().all(|v| *v > -1.5) && hi.iter().all(|v| *v < 1.5));
    }
}
