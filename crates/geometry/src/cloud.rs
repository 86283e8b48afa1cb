//! The point cloud: positions with optional per-point normals and colours.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{Error, Result};

/// A point cloud in one coordinate frame.
///
/// Positions are `f32` (scans are metre-scale and f32 keeps 10 µm resolution at 100 m while
/// halving memory traffic); transforms are `f64` ([`crate::transform`]). Optional attributes,
/// when present, have exactly one entry per point: every constructor and mutator checks it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    positions: Vec<Point3<f32>>,
    normals: Option<Vec<Vector3<f32>>>,
    colors: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    /// A cloud with positions only.
    pub fn new(positions: Vec<Point3<f32>>) -> Self {
        Self { positions, normals: None, colors: None }
    }

    /// Attaches unit normals, one per point.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] if `normals.len() != self.len()`.
    pub fn with_normals(mut self, normals: Vec<Vector3<f32>>) -> Result<Self> {
        self.set_normals(normals)?;
        Ok(self)
    }

    /// Attaches 8-bit RGB colours, one per point.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] if `colors.len() != self.len()`.
    pub fn with_colors(mut self, colors: Vec<[u8; 3]>) -> Result<Self> {
        check_len("PointCloud::with_colors", "colors", colors.len(), self.len())?;
        self.colors = Some(colors);
        Ok(self)
    }

    /// Replaces the normals.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] if `normals.len() != self.len()`.
    pub fn set_normals(&mut self, normals: Vec<Vector3<f32>>) -> Result<()> {
        check_len("PointCloud::set_normals", "normals", normals.len(), self.len())?;
        self.normals = Some(normals);
        Ok(())
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The positions, in the cloud's frame, metres.
    pub fn positions(&self) -> &[Point3<f32>] {
        &self.positions
    }

    /// The normals, if the cloud has them.
    pub fn normals(&self) -> Option<&[Vector3<f32>]> {
        self.normals.as_deref()
    }

    /// The colours, if the cloud has them.
    pub fn colors(&self) -> Option<&[[u8; 3]]> {
        self.colors.as_deref()
    }

    /// Position `i` widened to f64, the precision every estimator works in.
    ///
    /// # Panics
    /// If `i >= self.len()` (an indexing bug, not an input error).
    pub fn position_f64(&self, i: usize) -> Point3<f64> {
        self.positions[i].cast::<f64>()
    }

    /// A new cloud holding the points at `indices`, in that order, with their attributes.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if an index is out of range.
    pub fn select(&self, indices: &[u32]) -> Result<Self> {
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= self.len()) {
            return Err(Error::InvalidParameter {
                op: "PointCloud::select",
                name: "index",
                value: bad.to_string(),
                reason: "out of range",
            });
        }
        let pick = |i: &u32| *i as usize;
        Ok(Self {
            positions: indices.iter().map(|i| self.positions[pick(i)]).collect(),
            normals: self.normals.as_ref().map(|n| indices.iter().map(|i| n[pick(i)]).collect()),
            colors: self.colors.as_ref().map(|c| indices.iter().map(|i| c[pick(i)]).collect()),
        })
    }

    /// The cloud mapped by `t_new_from_cloud` (positions moved, normals rotated).
    pub fn transformed(&self, t_new_from_cloud: &Isometry3<f64>) -> Self {
        let t = t_new_from_cloud.cast::<f32>();
        Self {
            positions: self.positions.iter().map(|p| t * p).collect(),
            normals: self.normals.as_ref().map(|n| n.iter().map(|v| t.rotation * v).collect()),
            colors: self.colors.clone(),
        }
    }

    /// The axis-aligned bounding box `(min, max)`, or `None` for an empty cloud.
    pub fn bounding_box(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }

    /// The mean of the positions, in f64, or `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3<f64>> {
        if self.is_empty() {
            return None;
        }
        let sum = self
            .positions
            .iter()
            .fold(Vector3::<f64>::zeros(), |acc, p| acc + p.coords.cast::<f64>());
        Some(Point3::from(sum / self.len() as f64))
    }
}

fn check_len(op: &'static str, what: &'static str, got: usize, expected: usize) -> Result<()> {
    if got == expected { Ok(()) } else { Err(Error::LengthMismatch { op, what, got, expected }) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn three() -> PointCloud {
        PointCloud::new(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 2.0, 3.0),
            Point3::new(-1.0, 4.0, 0.5),
        ])
    }

    #[test]
    fn attributes_must_match_length() {
        let err = three().with_normals(vec![Vector3::z(); 2]).unwrap_err();
        assert!(matches!(err, Error::LengthMismatch { got: 2, expected: 3, .. }));
        assert!(three().with_colors(vec![[1, 2, 3]; 3]).is_ok());
    }

    #[test]
    fn select_keeps_attributes_and_rejects_bad_index() {
        let c = three().with_colors(vec![[1, 0, 0], [0, 1, 0], [0, 0, 1]]).unwrap();
        let s = c.select(&[2, 0]).unwrap();
        assert_eq!(s.positions()[0], Point3::new(-1.0, 4.0, 0.5));
        assert_eq!(s.colors().unwrap(), &[[0, 0, 1], [1, 0, 0]]);
        assert!(c.select(&[3]).is_err());
    }

    #[test]
    fn bounding_box_and_centroid() {
        let (lo, hi) = three().bounding_box().unwrap();
        assert_eq!(lo, Point3::new(-1.0, 0.0, 0.0));
        assert_eq!(hi, Point3::new(1.0, 4.0, 3.0));
        let c = three().centroid().unwrap();
        assert!((c - Point3::new(0.0, 2.0, 3.5 / 3.0)).norm() < 1e-9);
        assert!(PointCloud::default().bounding_box().is_none());
    }

    #[test]
    fn transform_rotates_normals() {
        let c = three().with_normals(vec![Vector3::x(); 3]).unwrap();
        let t =
            Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::z() * std::f64::consts::FRAC_PI_2);
        let m = c.transformed(&t);
        assert!((m.normals().unwrap()[0] - Vector3::y()).norm() < 1e-6);
        assert!((m.positions()[1] - Point3::new(-1.0, 1.0, 3.0)).norm() < 1e-6);
    }
}
