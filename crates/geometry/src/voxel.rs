//! Voxel-grid subsampling on sorted, packed integer keys.
//!
//! A point `p` falls in the voxel `c = round(p / voxel_m)` per axis, with ties rounded to even
//! (`torch.round`, the rounding of the reference implementation, ../shared/SPEC.md §1.2 and
//! §3.3), so that the same cloud gives the same voxels as the reference. Keys pack the three
//! coordinates, offset by their minimum, into 21 bits each of a `u64`; sorting the keys groups
//! the points of a voxel without a hash map and gives a deterministic output order (ascending
//! key, i.e. z fastest).

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};

/// Bits per axis in a packed voxel key.
const AXIS_BITS: u32 = 21;
/// Largest coordinate span (in voxels) per axis a key can hold.
pub const MAX_VOXEL_SPAN: i64 = 1 << AXIS_BITS;

/// What a voxel keeps of its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VoxelMode {
    /// The mean position (and mean normal, re-normalised, and mean colour) of its points.
    Mean,
    /// One of its points unchanged: the first in input order (the reference's "last" mode
    /// shuffles first; shuffle the input to get a random representative).
    Representative,
}

/// The result of [`voxelize`].
#[derive(Debug, Clone)]
pub struct Voxelized {
    /// One point per occupied voxel, in ascending key order.
    pub cloud: PointCloud,
    /// Integer voxel coordinates of each output point, `round(p / voxel_m)`.
    pub coords: Vec<[i32; 3]>,
    /// For every input point, the index of its voxel in `cloud` (gathers per-voxel features
    /// back to every point).
    pub point_to_voxel: Vec<u32>,
    /// For every voxel, the input index of its representative (first point in input order).
    pub representative: Vec<u32>,
}

/// The integer voxel coordinate of `p` at `voxel_m` (round half to even).
pub fn voxel_coord(p: &Point3<f32>, voxel_m: f32) -> [i64; 3] {
    [p.x, p.y, p.z].map(|v| (v / voxel_m).round_ties_even() as i64)
}

/// Subsamples `cloud` to one point per occupied voxel of side `voxel_m`.
///
/// # Errors
/// [`Error::InvalidParameter`] if `voxel_m` is not a positive finite number or the cloud
/// spans more than [`MAX_VOXEL_SPAN`] voxels on an axis, [`Error::TooFewPoints`] for an empty
/// cloud, and for non-finite coordinates.
pub fn voxelize(cloud: &PointCloud, voxel_m: f32, mode: VoxelMode) -> Result<Voxelized> {
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return Err(Error::InvalidParameter {
            op: "voxelize",
            name: "voxel_m",
            value: voxel_m.to_string(),
            reason: "must be a positive finite length",
        });
    }
    if cloud.is_empty() {
        return Err(Error::TooFewPoints { op: "voxelize", needed: 1, got: 0 });
    }
    if u32::try_from(cloud.len()).is_err() {
        return Err(Error::InvalidParameter {
            op: "voxelize",
            name: "cloud",
            value: cloud.len().to_string(),
            reason: "more than u32::MAX points",
        });
    }
    if cloud.positions().iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidParameter {
            op: "voxelize",
            name: "cloud",
            value: "non-finite coordinate".into(),
            reason: "every coordinate must be finite",
        });
    }
    let coords: Vec<[i64; 3]> =
        cloud.positions().par_iter().map(|p| voxel_coord(p, voxel_m)).collect();
    let (lo, hi) = coords.iter().fold(([i64::MAX; 3], [i64::MIN; 3]), |(lo, hi), c| {
        (std::array::from_fn(|a| lo[a].min(c[a])), std::array::from_fn(|a| hi[a].max(c[a])))
    });
    if (0..3).any(|a| hi[a] - lo[a] >= MAX_VOXEL_SPAN) {
        return Err(Error::InvalidParameter {
            op: "voxelize",
            name: "voxel_m",
            value: voxel_m.to_string(),
            reason: "the cloud spans more than 2^21 voxels on an axis; use a larger voxel",
        });
    }
    let pack = |c: &[i64; 3]| -> u64 {
        let rel = |a: usize| (c[a] - lo[a]) as u64;
        (rel(0) << (2 * AXIS_BITS)) | (rel(1) << AXIS_BITS) | rel(2)
    };
    // (key, input index): unique, so an unstable sort is deterministic and keeps input order
    // within a voxel.
    let mut keyed: Vec<(u64, u32)> =
        coords.par_iter().enumerate().map(|(i, c)| (pack(c), i as u32)).collect();
    keyed.par_sort_unstable();

    let mut starts: Vec<usize> = Vec::new();
    for (k, w) in keyed.iter().enumerate() {
        if k == 0 || keyed[k - 1].0 != w.0 {
            starts.push(k);
        }
    }
    let n_voxels = starts.len();
    let mut point_to_voxel = vec![0u32; cloud.len()];
    for (v, range) in voxel_ranges(&starts, keyed.len()).enumerate() {
        for &(_, i) in &keyed[range] {
            point_to_voxel[i as usize] = v as u32;
        }
    }
    let representative: Vec<u32> = starts.iter().map(|&s| keyed[s].1).collect();
    let out_coords: Vec<[i32; 3]> =
        representative.iter().map(|&i| coords[i as usize].map(|v| v as i32)).collect();
    let out_cloud = match mode {
        VoxelMode::Representative => cloud.select(&representative)?,
        VoxelMode::Mean => mean_per_voxel(cloud, &keyed, &starts)?,
    };
    debug_assert_eq!(out_cloud.len(), n_voxels);
    Ok(Voxelized { cloud: out_cloud, coords: out_coords, point_to_voxel, representative })
}

fn voxel_ranges(starts: &[usize], total: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    starts.iter().enumerate().map(move |(v, &s)| s..starts.get(v + 1).copied().unwrap_or(total))
}

fn mean_per_voxel(
    cloud: &PointCloud,
    keyed: &[(u64, u32)],
    starts: &[usize],
) -> Result<PointCloud> {
    let ranges: Vec<_> = voxel_ranges(starts, keyed.len()).collect();
    let members = |r: &std::ops::Range<usize>| keyed[r.clone()].iter().map(|&(_, i)| i as usize);
    let positions: Vec<Point3<f32>> = ranges
        .par_iter()
        .map(|r| {
            // Accumulate in f64: a voxel of a dense scan can hold thousands of points.
            let sum = members(r).fold(Vector3::<f64>::zeros(), |acc, i| {
                acc + cloud.positions()[i].coords.cast::<f64>()
            });
            Point3::from((sum / r.len() as f64).cast::<f32>())
        })
        .collect();
    let mut out = PointCloud::new(positions);
    if let Some(normals) = cloud.normals() {
        let mean_normals = ranges
            .par_iter()
            .map(|r| {
                let sum = members(r).fold(Vector3::<f32>::zeros(), |acc, i| acc + normals[i]);
                // Opposite normals can cancel; fall back to the representative's.
                sum.try_normalize(1e-12).unwrap_or(normals[keyed[r.start].1 as usize])
            })
            .collect();
        out.set_normals(mean_normals)?;
    }
    if let Some(colors) = cloud.colors() {
        let mean_colors = ranges
            .iter()
            .map(|r| {
                let mut sum = [0u64; 3];
                for i in members(r) {
                    for (s, c) in sum.iter_mut().zip(colors[i]) {
                        *s += u64::from(c);
                    }
                }
                let n = r.len() as u64;
                sum.map(|s| ((s + n / 2) / n) as u8)
            })
            .collect();
        out = out.with_colors(mean_colors)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(points: &[[f32; 3]]) -> PointCloud {
        PointCloud::new(points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect())
    }

    #[test]
    fn rounds_half_to_even_like_the_reference() {
        // 0.5 / 1.0 rounds to 0, 1.5 to 2, -0.5 to 0, -1.5 to -2.
        let c = cloud(&[[0.5, 1.5, -0.5], [-1.5, 2.5, 0.49]]);
        let v = voxelize(&c, 1.0, VoxelMode::Representative).unwrap();
        let mut coords = v.coords.clone();
        coords.sort_unstable();
        assert_eq!(coords, vec![[-2, 2, 0], [0, 2, 0]]);
    }

    #[test]
    fn mean_mode_averages_and_maps_every_point() {
        let c = cloud(&[[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [5.0, 5.0, 5.0], [0.1, 0.3, 0.0]]);
        let v = voxelize(&c, 1.0, VoxelMode::Mean).unwrap();
        assert_eq!(v.cloud.len(), 2);
        let near = v.point_to_voxel[0] as usize;
        assert_eq!(v.point_to_voxel[1] as usize, near);
        assert_eq!(v.point_to_voxel[3] as usize, near);
        assert_ne!(v.point_to_voxel[2] as usize, near);
        let m = v.cloud.positions()[near];
        assert!((m - Point3::new(0.1, 0.1, 0.0)).norm() < 1e-6);
        assert_eq!(v.representative[near], 0);
    }

    #[test]
    fn representative_keeps_an_input_point() {
        let c = cloud(&[[0.3, 0.0, 0.0], [0.1, 0.0, 0.0]]);
        let v = voxelize(&c, 1.0, VoxelMode::Representative).unwrap();
        assert_eq!(v.cloud.positions(), &[Point3::new(0.3, 0.0, 0.0)]);
    }

    #[test]
    fn output_is_independent_of_input_order_in_mean_mode() {
        let pts: Vec<[f32; 3]> = (0..500)
            .map(|i| [(i % 7) as f32 * 0.31, (i % 11) as f32 * 0.17, (i % 5) as f32 * 0.53])
            .collect();
        let mut rev = pts.clone();
        rev.reverse();
        let a = voxelize(&cloud(&pts), 0.25, VoxelMode::Mean).unwrap();
        let b = voxelize(&cloud(&rev), 0.25, VoxelMode::Mean).unwrap();
        assert_eq!(a.coords, b.coords);
        for (p, q) in a.cloud.positions().iter().zip(b.cloud.positions()) {
            assert!((p - q).norm() < 1e-5);
        }
    }

    #[test]
    fn rejects_bad_input() {
        let c = cloud(&[[0.0, 0.0, 0.0]]);
        assert!(voxelize(&c, 0.0, VoxelMode::Mean).is_err());
        assert!(voxelize(&c, f32::NAN, VoxelMode::Mean).is_err());
        assert!(voxelize(&PointCloud::default(), 1.0, VoxelMode::Mean).is_err());
        let wide = cloud(&[[0.0, 0.0, 0.0], [1.0e4, 0.0, 0.0]]);
        assert!(voxelize(&wide, 1.0e-3, VoxelMode::Mean).is_err());
        assert!(voxelize(&cloud(&[[f32::INFINITY, 0.0, 0.0]]), 1.0, VoxelMode::Mean).is_err());
    }
}
