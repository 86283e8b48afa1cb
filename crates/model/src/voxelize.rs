//! Quantising a batch of clouds onto one voxel grid, and the map back from points to voxels
//! (the "Rescale" gather of SPEC §1.2).

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};
use msreg_sparse_conv::coords::{CoordSet, VoxelCoord, pack_key};
use msreg_sparse_conv::{SparseTensor, kernel_map::KernelMapCache};
use nalgebra::Point3;
use rayon::prelude::*;

use crate::error::{Error, Result};

/// A batch of clouds on one grid: the U-Net input (one voxel per occupied cell, feature 1)
/// and, for every point of every cloud in order, the row of its voxel.
#[derive(Debug, Clone)]
pub struct VoxelizedBatch {
    /// Stride-1 sparse tensor with one all-ones channel; batch index = cloud index.
    pub tensor: SparseTensor,
    /// `u32` tensor of length Σ Nᵢ: row of `tensor` holding each point.
    pub point_rows: Tensor,
}

/// Quantises every cloud at `grid_m` with `round(p / grid_m)` (ties to even, like
/// `torch.round`, SPEC §1.2), cloud `b` in batch `b`.
///
/// # Errors
/// [`Error::Input`] for an empty batch, an empty cloud, a non-finite coordinate, or a
/// coordinate whose voxel index does not fit the packed key.
pub fn voxelize_batch(
    clouds: &[&[Point3<f32>]],
    grid_m: f64,
    device: &Device,
) -> Result<VoxelizedBatch> {
    if clouds.is_empty() {
        return Err(Error::Input("an empty batch of clouds".into()));
    }
    if let Some(b) = clouds.iter().position(|c| c.is_empty()) {
        return Err(Error::Input(format!("cloud {b} of the batch has no point")));
    }
    let mut keys = Vec::with_capacity(clouds.iter().map(|c| c.len()).sum());
    for (b, cloud) in clouds.iter().enumerate() {
        let batch = i32::try_from(b).map_err(|_| Error::Input("too many clouds".into()))?;
        let cloud_keys = cloud
            .par_iter()
            .map(|p| point_key(batch, p, grid_m))
            .collect::<Result<Vec<u64>>>()
            .map_err(|e| Error::Input(format!("cloud {b}: {e}")))?;
        keys.extend(cloud_keys);
    }
    let mut unique = keys.clone();
    unique.par_sort_unstable();
    unique.dedup();
    let point_rows: Vec<u32> =
        keys.par_iter().map(|k| unique.partition_point(|u| u < k) as u32).collect();
    let n_voxels = unique.len();
    let set: Arc<CoordSet> = CoordSet::from_sorted_keys(unique)?;
    let ones = Tensor::ones((n_voxels, 1), DType::F32, device)?;
    let tensor = SparseTensor::from_sorted(set, ones, 1, Arc::new(KernelMapCache::new()))?;
    let n_points = point_rows.len();
    Ok(VoxelizedBatch { tensor, point_rows: Tensor::from_vec(point_rows, n_points, device)? })
}

fn point_key(batch: i32, p: &Point3<f32>, grid_m: f64) -> Result<u64> {
    let cell = |v: f32| -> Result<i32> {
        let q = (f64::from(v) / grid_m).round_ties_even();
        if q.is_finite() && q.abs() < f64::from(i32::MAX) {
            Ok(q as i32)
        } else {
            Err(Error::Input(format!(
                "point ({}, {}, {}) has no voxel at {grid_m} m",
                p.x, p.y, p.z
            )))
        }
    };
    let c = VoxelCoord::new(batch, cell(p.x)?, cell(p.y)?, cell(p.z)?);
    pack_key(c).map_err(|e| Error::Input(format!("{e} (grid {grid_m} m)")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_share_their_voxel_and_batches_stay_apart() {
        let a =
            [Point3::new(0.0, 0.0, 0.0), Point3::new(0.004, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)];
        let b = [Point3::new(0.0, 0.0, 0.0)];
        let v = voxelize_batch(&[&a, &b], 0.02, &Device::Cpu).unwrap();
        assert_eq!(v.tensor.len(), 3, "two voxels in cloud 0, one in cloud 1");
        let rows = v.point_rows.to_vec1::<u32>().unwrap();
        assert_eq!(rows[0], rows[1]);
        assert_ne!(rows[0], rows[2]);
        assert_ne!(rows[0], rows[3], "same cell, other cloud");
        let c = v.tensor.coords().coord(rows[2] as usize).unwrap();
        assert_eq!((c.batch, c.x, c.y, c.z), (0, 5, 0, 0));
    }

    #[test]
    fn rounding_is_half_to_even_like_torch() {
        // 0.5 and 2.5 voxels round to 0 and 2; 1.5 to 2.
        let pts = [0.5f32, 1.5, 2.5].map(|x| Point3::new(x, 0.0, 0.0));
        let v = voxelize_batch(&[&pts], 1.0, &Device::Cpu).unwrap();
        let rows = v.point_rows.to_vec1::<u32>().unwrap();
        let xs: Vec<i32> =
            rows.iter().map(|&r| v.tensor.coords().coord(r as usize).unwrap().x).collect();
        assert_eq!(xs, vec![0, 2, 2]);
    }

    #[test]
    fn bad_input_is_an_error() {
        let nan = [Point3::new(f32::NAN, 0.0, 0.0)];
        assert!(
            voxelize_batch(&[&nan], 0.02, &Device::Cpu)
                .unwrap_err()
                .to_string()
                .contains("cloud 0")
        );
        let far = [Point3::new(1e9f32, 0.0, 0.0)];
        assert!(voxelize_batch(&[&far], 0.02, &Device::Cpu).is_err());
        assert!(voxelize_batch(&[], 0.02, &Device::Cpu).is_err());
        let empty: [Point3<f32>; 0] = [];
        assert!(voxelize_batch(&[&empty], 0.02, &Device::Cpu).is_err());
    }
}
