//! A cloud whose points remember where they came from, so that correspondences computed on
//! the base cloud survive crops, resampling and voxel grids (../shared/SPEC.md §2.2,
//! `tracked_matches`).

use msreg_geometry::PointCloud;
use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

use crate::error::{Error, Result};

/// A point cloud plus, for every point, the id of the base-cloud point it derives from, the
/// linear map applied to the cloud since the base, and the sensor position.
///
/// Invariants: `ids.len() == cloud.len()`; `t_cloud_from_base` is what every geometric
/// transform applied so far composes to (noise and subsampling excluded), so that
/// `t_cloud_from_base⁻¹ · p` is a point's base position up to noise.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedCloud {
    cloud: PointCloud,
    ids: Vec<u32>,
    t_cloud_from_base: Matrix4<f64>,
    sensor_m: Option<Point3<f32>>,
}

impl TrackedCloud {
    /// The base cloud itself: point `i` gets id `i`, the map is the identity.
    ///
    /// # Errors
    /// [`Error::Geometry`] (invalid parameter) for more than `u32::MAX` points.
    pub fn new(cloud: PointCloud) -> Result<Self> {
        let n =
            u32::try_from(cloud.len()).map_err(|_| msreg_geometry::Error::InvalidParameter {
                op: "TrackedCloud::new",
                name: "cloud",
                value: cloud.len().to_string(),
                reason: "more than u32::MAX points",
            })?;
        Ok(Self {
            cloud,
            ids: (0..n).collect(),
            t_cloud_from_base: Matrix4::identity(),
            sensor_m: None,
        })
    }

    /// The same cloud with the sensor at `sensor_m` (in the cloud's frame).
    pub fn with_sensor(mut self, sensor_m: Point3<f32>) -> Self {
        self.sensor_m = Some(sensor_m);
        self
    }

    /// The points.
    pub fn cloud(&self) -> &PointCloud {
        &self.cloud
    }

    /// For every point, the id of its base point.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.cloud.len()
    }

    /// Whether no point is left.
    pub fn is_empty(&self) -> bool {
        self.cloud.is_empty()
    }

    /// The affine map (homogeneous 4×4) from base coordinates to this cloud's coordinates.
    pub fn t_cloud_from_base(&self) -> &Matrix4<f64> {
        &self.t_cloud_from_base
    }

    /// The sensor position in this cloud's frame, when known.
    pub fn sensor_m(&self) -> Option<Point3<f32>> {
        self.sensor_m
    }

    /// The points at `rows` (repeats allowed), ids and attributes following.
    ///
    /// # Errors
    /// [`Error::Geometry`] if a row is out of range.
    pub fn select(&self, rows: &[u32]) -> Result<Self> {
        let cloud = self.cloud.select(rows)?;
        let ids = rows.iter().map(|&r| self.ids[r as usize]).collect();
        Ok(Self { cloud, ids, t_cloud_from_base: self.t_cloud_from_base, sensor_m: self.sensor_m })
    }

    /// The points for which `keep` holds.
    ///
    /// # Errors
    /// [`Error::NothingLeft`] (naming `op`) if no point is kept.
    pub fn retain(&self, op: &'static str, keep: impl Fn(&Point3<f32>) -> bool) -> Result<Self> {
        let rows: Vec<u32> = self
            .cloud
            .positions()
            .iter()
            .enumerate()
            .filter(|(_, p)| keep(p))
            .map(|(i, _)| i as u32)
            .collect();
        if rows.is_empty() {
            return Err(Error::NothingLeft { op, input: self.len() });
        }
        self.select(&rows)
    }

    /// Maps every point by the linear map `m` (rotation, scale): positions `m p`, normals
    /// by the inverse transpose (re-normalised), the sensor with the points.
    ///
    /// # Errors
    /// [`Error::Geometry`] if `m` is singular (the normals could not be mapped).
    pub fn apply_linear(self, m: &Matrix3<f64>) -> Result<Self> {
        let normal_map = m.try_inverse().map(|inv| inv.transpose()).ok_or(
            msreg_geometry::Error::InvalidParameter {
                op: "TrackedCloud::apply_linear",
                name: "matrix",
                value: format!("{m:?}"),
                reason: "singular",
            },
        )?;
        let mf = m.cast::<f32>();
        let nf = normal_map.cast::<f32>();
        let positions =
            self.cloud.positions().iter().map(|p| Point3::from(mf * p.coords)).collect();
        let normals = self
            .cloud
            .normals()
            .map(|n| n.iter().map(|v| (nf * v).try_normalize(1e-12).unwrap_or(*v)).collect());
        let mut h = Matrix4::identity();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(m);
        let sensor_m = self.sensor_m.map(|s| Point3::from(mf * s.coords));
        let cloud = rebuild(&self.cloud, positions, normals)?;
        Ok(Self { cloud, ids: self.ids, t_cloud_from_base: h * self.t_cloud_from_base, sensor_m })
    }

    /// Moves every point by `offsets[i]` (noise: not recorded in the map).
    ///
    /// # Errors
    /// [`Error::Geometry`] if `offsets` does not have one entry per point.
    pub fn displace(self, offsets: &[Vector3<f32>]) -> Result<Self> {
        if offsets.len() != self.len() {
            return Err(msreg_geometry::Error::LengthMismatch {
                op: "TrackedCloud::displace",
                what: "offsets",
                got: offsets.len(),
                expected: self.len(),
            }
            .into());
        }
        let positions = self.cloud.positions().iter().zip(offsets).map(|(p, d)| p + d).collect();
        let normals = self.cloud.normals().map(<[_]>::to_vec);
        let cloud = rebuild(&self.cloud, positions, normals)?;
        Ok(Self { cloud, ..self })
    }

    /// Replaces the points by `cloud`, whose point `i` derives from base id `ids[i]` (a voxel
    /// grid's output).
    ///
    /// # Errors
    /// [`Error::Geometry`] (length mismatch) if the lengths differ.
    pub fn replaced(self, cloud: PointCloud, ids: Vec<u32>) -> Result<Self> {
        if ids.len() != cloud.len() {
            return Err(msreg_geometry::Error::LengthMismatch {
                op: "TrackedCloud::replaced",
                what: "ids",
                got: ids.len(),
                expected: cloud.len(),
            }
            .into());
        }
        Ok(Self { cloud, ids, ..self })
    }

    /// For every base id below `n_base`, its row in this cloud, or `u32::MAX` if it is gone.
    /// A duplicated id maps to its last row, as the reference's dict does.
    pub fn rows_by_id(&self, n_base: usize) -> Vec<u32> {
        let mut rows = vec![u32::MAX; n_base];
        for (row, &id) in self.ids.iter().enumerate() {
            if let Some(slot) = rows.get_mut(id as usize) {
                *slot = row as u32;
            }
        }
        rows
    }

    /// The cloud and the ids.
    pub fn into_parts(self) -> (PointCloud, Vec<u32>) {
        (self.cloud, self.ids)
    }
}

/// `old`'s colours with new positions and normals.
fn rebuild(
    old: &PointCloud,
    positions: Vec<Point3<f32>>,
    normals: Option<Vec<Vector3<f32>>>,
) -> Result<PointCloud> {
    let mut cloud = PointCloud::new(positions);
    if let Some(n) = normals {
        cloud.set_normals(n)?;
    }
    if let Some(c) = old.colors() {
        cloud = cloud.with_colors(c.to_vec())?;
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> TrackedCloud {
        let pts = (0..n).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        TrackedCloud::new(PointCloud::new(pts)).unwrap()
    }

    #[test]
    fn select_and_retain_carry_ids() {
        let t = line(6).select(&[5, 1, 1, 3]).unwrap();
        assert_eq!(t.ids(), &[5, 1, 1, 3]);
        let r = t.retain("test", |p| p.x > 2.0).unwrap();
        assert_eq!(r.ids(), &[5, 3]);
        assert!(matches!(r.retain("test", |_| false), Err(Error::NothingLeft { input: 2, .. })));
        let rows = t.rows_by_id(6);
        assert_eq!(rows[1], 2, "the last duplicate wins");
        assert_eq!(rows[0], u32::MAX);
    }

    #[test]
    fn linear_maps_compose_and_map_normals() {
        let cloud = PointCloud::new(vec![Point3::new(1.0, 1.0, 0.0)])
            .with_normals(vec![Vector3::new(1.0, -1.0, 0.0).normalize()])
            .unwrap();
        let s = Matrix3::from_diagonal(&Vector3::new(2.0, 1.0, 1.0));
        let t = TrackedCloud::new(cloud).unwrap().apply_linear(&s).unwrap();
        let t = t.apply_linear(&s).unwrap();
        assert!((t.cloud().positions()[0] - Point3::new(4.0, 1.0, 0.0)).norm() < 1e-6);
        // The normal stays perpendicular to the (stretched) surface direction (1, 1, 0) → (4, 1, 0).
        let n = t.cloud().normals().unwrap()[0];
        assert!(n.dot(&Vector3::new(4.0, 1.0, 0.0)).abs() < 1e-6);
        assert!((t.t_cloud_from_base()[(0, 0)] - 4.0).abs() < 1e-12);
        assert!(
            TrackedCloud::new(PointCloud::new(vec![Point3::origin()]))
                .unwrap()
                .apply_linear(&Matrix3::zeros())
                .is_err()
        );
    }
}
