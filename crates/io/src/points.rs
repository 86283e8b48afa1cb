//! What every reader produces before validation, and the one place that turns it into a
//! [`PointCloud`]: dropping non-finite points, counting them, refusing an empty result.

use msreg_geometry::PointCloud;
use nalgebra::{Point3, Vector3};

use crate::error::Result;
use crate::{Format, LoadReport, parse_error};

/// Which optional attributes a reader found in the file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Attributes {
    /// Per-point normals.
    pub(crate) normals: bool,
    /// Per-point RGB colours.
    pub(crate) colors: bool,
}

/// Points as decoded, possibly with non-finite coordinates, attributes one per point.
#[derive(Debug, Clone, Default)]
pub(crate) struct RawPoints {
    pub(crate) positions: Vec<Point3<f32>>,
    pub(crate) normals: Option<Vec<Vector3<f32>>>,
    pub(crate) colors: Option<Vec<[u8; 3]>>,
}

impl RawPoints {
    /// Empty storage for `capacity` points (a bound the caller derived from the input size).
    pub(crate) fn with_capacity(capacity: usize, attributes: Attributes) -> Self {
        Self {
            positions: Vec::with_capacity(capacity),
            normals: attributes.normals.then(|| Vec::with_capacity(capacity)),
            colors: attributes.colors.then(|| Vec::with_capacity(capacity)),
        }
    }

    /// Appends one point; the attributes are ignored where the storage has none.
    pub(crate) fn push(&mut self, position: [f32; 3], normal: [f32; 3], color: [u8; 3]) {
        self.positions.push(Point3::from(position));
        if let Some(n) = &mut self.normals {
            n.push(Vector3::from(normal));
        }
        if let Some(c) = &mut self.colors {
            c.push(color);
        }
    }

    /// Number of points decoded.
    pub(crate) fn len(&self) -> usize {
        self.positions.len()
    }

    /// The cloud without its non-finite points, and the report.
    ///
    /// Normals are kept as read (a non-finite normal does not drop its point: the position is
    /// still a valid measurement).
    ///
    /// # Errors
    /// [`crate::Error::Parse`] if no point is left.
    pub(crate) fn finish(self, name: &str, format: Format) -> Result<(PointCloud, LoadReport)> {
        let points_read = self.len();
        let finite = |p: &Point3<f32>| p.iter().all(|v| v.is_finite());
        let dropped = self.positions.iter().filter(|p| !finite(p)).count();
        let (positions, normals, colors) = if dropped == 0 {
            (self.positions, self.normals, self.colors)
        } else {
            let keep: Vec<bool> = self.positions.iter().map(finite).collect();
            (
                keep_where(self.positions, &keep),
                self.normals.map(|v| keep_where(v, &keep)),
                self.colors.map(|v| keep_where(v, &keep)),
            )
        };
        if positions.is_empty() {
            let why = if points_read == 0 {
                "the file holds no point".to_owned()
            } else {
                format!("all {points_read} points have non-finite coordinates")
            };
            return Err(parse_error(name, why));
        }
        let mut cloud = PointCloud::new(positions);
        if let Some(n) = normals {
            cloud.set_normals(n)?;
        }
        if let Some(c) = colors {
            cloud = cloud.with_colors(c)?;
        }
        let report = LoadReport { format, points_read, dropped_non_finite: dropped, gzip: false };
        Ok((cloud, report))
    }
}

fn keep_where<T>(values: Vec<T>, keep: &[bool]) -> Vec<T> {
    values.into_iter().zip(keep).filter_map(|(x, &k)| k.then_some(x)).collect()
}

/// An 8-bit colour channel from a stored value: integers are clamped to 0..=255, floats are
/// taken as 0..1 (the PLY and OFF convention for float colours).
pub(crate) fn color_channel(value: f64, is_float: bool) -> u8 {
    let scaled = if is_float { value * 255.0 } else { value };
    if scaled.is_nan() {
        0
    } else {
        // In range after the clamp, so the cast neither wraps nor saturates.
        scaled.round().clamp(0.0, 255.0) as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finish_drops_non_finite_points_with_their_attributes() {
        let mut raw = RawPoints::with_capacity(3, Attributes { normals: true, colors: true });
        raw.push([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1, 2, 3]);
        raw.push([f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [4, 5, 6]);
        raw.push([1.0, f32::INFINITY, 0.0], [0.0, 1.0, 0.0], [4, 5, 6]);
        raw.push([2.0, 0.0, 0.0], [1.0, 0.0, 0.0], [7, 8, 9]);
        let (cloud, report) = raw.finish("m", Format::Ply).unwrap();
        assert_eq!(cloud.len(), 2);
        assert_eq!(report.dropped_non_finite, 2);
        assert_eq!(report.points_read, 4);
        assert_eq!(cloud.colors().unwrap(), &[[1, 2, 3], [7, 8, 9]]);
        assert_eq!(cloud.normals().unwrap()[1], Vector3::x());
    }

    #[test]
    fn finish_rejects_an_all_nan_or_empty_cloud() {
        let mut raw = RawPoints::default();
        raw.push([f32::NAN; 3], [0.0; 3], [0; 3]);
        let err = raw.finish("m", Format::Xyz).unwrap_err().to_string();
        assert!(err.contains("non-finite"), "{err}");
        let err = RawPoints::default().finish("m", Format::Xyz).unwrap_err();
        assert!(err.to_string().contains("no point"), "{err}");
    }

    #[test]
    fn color_channels_scale_floats_and_clamp_integers() {
        assert_eq!(color_channel(1.0, true), 255);
        assert_eq!(color_channel(0.5, true), 128);
        assert_eq!(color_channel(300.0, false), 255);
        assert_eq!(color_channel(-3.0, false), 0);
        assert_eq!(color_channel(f64::NAN, true), 0);
    }
}
