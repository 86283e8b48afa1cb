//! The triangle mesh type and the validation between a parsed file and it.

use msreg_geometry::Error as GeometryError;
use nalgebra::Point3;

use crate::error::Result;
use crate::parse_error;
use crate::points::RawPoints;

/// A mesh file as parsed: vertices (with their attributes) and triangles, not yet validated.
#[derive(Debug, Clone, Default)]
pub(crate) struct RawMesh {
    pub(crate) points: RawPoints,
    pub(crate) triangles: Vec<[u32; 3]>,
    /// Whether the file declared faces at all (a PLY file may have no `face` element).
    pub(crate) has_faces: bool,
}

/// Appends polygon `corners` fan-triangulated (`0 1 2`, `0 2 3`, ...) to `triangles`, which
/// is exact for the convex polygons that mesh files hold.
pub(crate) fn push_fan(triangles: &mut Vec<[u32; 3]>, corners: &[u32]) {
    if let Some((&first, rest)) = corners.split_first() {
        for pair in rest.windows(2) {
            if let [b, c] = *pair {
                triangles.push([first, b, c]);
            }
        }
    }
}

/// A triangle mesh: vertices and triangles indexing them, every index in range.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    vertices: Vec<Point3<f32>>,
    triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// A mesh of `vertices` and `triangles` (indices into `vertices`).
    ///
    /// # Errors
    /// [`crate::Error::Geometry`] ([`GeometryError::InvalidParameter`]) if an index is out of
    /// range or a vertex coordinate is not finite.
    pub fn new(vertices: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        validate(&vertices, &triangles).map_err(|reason| GeometryError::InvalidParameter {
            op: "TriangleMesh::new",
            name: "mesh",
            value: reason,
            reason: "every vertex must be finite and every index in range",
        })?;
        Ok(Self { vertices, triangles })
    }

    /// The mesh of a parsed file, with the file named in any error.
    pub(crate) fn from_raw(raw: RawMesh, name: &str) -> Result<Self> {
        if !raw.has_faces || raw.triangles.is_empty() {
            return Err(parse_error(name, "the file holds no face"));
        }
        let vertices = raw.points.positions;
        validate(&vertices, &raw.triangles).map_err(|reason| parse_error(name, reason))?;
        Ok(Self { vertices, triangles: raw.triangles })
    }

    /// The vertices, in the mesh's frame.
    pub fn vertices(&self) -> &[Point3<f32>] {
        &self.vertices
    }

    /// The triangles, as three indices into [`TriangleMesh::vertices`] each.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The three corners of triangle `i`, or `None` if `i` is out of range.
    pub fn triangle(&self, i: usize) -> Option<[Point3<f32>; 3]> {
        let [a, b, c] = *self.triangles.get(i)?;
        // Indices were validated against `vertices` at construction.
        let v = |k: u32| self.vertices.get(k as usize).copied();
        Some([v(a)?, v(b)?, v(c)?])
    }

    /// The axis-aligned bounding box of the vertices `(min, max)`, or `None` without any.
    pub fn bounding_box(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let first = *self.vertices.first()?;
        Some(self.vertices.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }

    /// The total area of the triangles, in the square of the vertex unit (computed in f64).
    pub fn surface_area(&self) -> f64 {
        (0..self.triangles.len()).filter_map(|i| self.triangle(i)).map(|t| triangle_area(&t)).sum()
    }

    /// The vertices and the triangles.
    pub fn into_parts(self) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        (self.vertices, self.triangles)
    }
}

/// Area of a triangle, in f64 so that thin triangles of a large mesh keep their weight.
pub(crate) fn triangle_area(t: &[Point3<f32>; 3]) -> f64 {
    let [a, b, c] = t.map(|p| p.cast::<f64>());
    0.5 * (b - a).cross(&(c - a)).norm()
}

fn validate(vertices: &[Point3<f32>], triangles: &[[u32; 3]]) -> std::result::Result<(), String> {
    if let Some(i) = vertices.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(format!("vertex {i} has a non-finite coordinate"));
    }
    let n = vertices.len();
    for (f, tri) in triangles.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&k| k as usize >= n) {
            return Err(format!("face {f}: vertex index {bad} out of range ({n} vertices)"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Point3<f32>> {
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ]
    }

    #[test]
    fn fan_triangulates_polygons() {
        let mut t = Vec::new();
        push_fan(&mut t, &[0, 1, 2, 3, 4]);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        push_fan(&mut t, &[7, 8]);
        assert_eq!(t.len(), 3);
    }

    #[test]
    fn new_checks_indices_and_finiteness() {
        let m = TriangleMesh::new(square(), vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        assert!((m.surface_area() - 1.0).abs() < 1e-12);
        assert_eq!(m.triangle(1).unwrap()[2], Point3::new(0.0, 1.0, 0.0));
        assert!(m.triangle(2).is_none());
        let err = TriangleMesh::new(square(), vec![[0, 1, 4]]).unwrap_err();
        assert!(err.to_string().contains("index 4 out of range"), "{err}");
        let mut v = square();
        v[1].x = f32::NAN;
        assert!(TriangleMesh::new(v, vec![[0, 1, 2]]).is_err());
    }

    #[test]
    fn from_raw_names_the_file() {
        let mut raw = RawMesh { has_faces: true, triangles: vec![[0, 1, 9]], ..RawMesh::default() };
        raw.points.positions = square();
        let err = TriangleMesh::from_raw(raw, "m.off").unwrap_err().to_string();
        assert!(err.starts_with("m.off: face 0: vertex index 9"), "{err}");
        let err = TriangleMesh::from_raw(RawMesh::default(), "m.off").unwrap_err();
        assert!(err.to_string().contains("no face"), "{err}");
    }
}
