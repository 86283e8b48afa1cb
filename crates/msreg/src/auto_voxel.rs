//! Choosing a base voxel size from the data when the user gives none.

use msreg_geometry::PointCloud;
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::voxel::{VoxelMode, voxelize};

use crate::{Error, Result};

/// Points the FPFH-level cloud should have: Open3D's 3DMatch recipe (5 cm FPFH voxels on a
/// 3–4 m fragment) gives about this many, enough for FPFH and small enough for RANSAC.
const TARGET_FPFH_POINTS: f64 = 5000.0;

/// A base voxel size for `cloud` such that, at `fpfh_voxel_factor` times it, the cloud keeps
/// about 5000 points, and never finer than the cloud's median point spacing (a sparse cloud
/// would otherwise get a grid finer than its samples and empty neighbourhoods).
///
/// A scanned surface keeps `N(v) ≈ area / v²` voxels, so one trial voxelisation at a
/// hundredth of the bounding-box diagonal predicts the voxel that gives the target count; a
/// second pass corrects for the surface not being flat at that scale.
///
/// # Errors
/// If the cloud is empty or degenerate (all points coincide).
pub fn auto_base_voxel(cloud: &PointCloud, fpfh_voxel_factor: f32) -> Result<f32> {
    crate::error::check_positive_length("the FPFH factor", fpfh_voxel_factor)?;
    let (lo, hi) = cloud
        .bounding_box()
        .ok_or_else(|| Error::Input("cannot choose a voxel size for an empty cloud".into()))?;
    let diagonal = (hi - lo).norm();
    if !(diagonal.is_finite() && diagonal > 0.0) {
        return Err(Error::Input("cannot choose a voxel size: all points coincide".into()));
    }
    let mut voxel = diagonal / 100.0;
    for _ in 0..2 {
        let kept = voxelize(cloud, voxel, VoxelMode::Representative)?.cloud.len() as f64;
        voxel *= (kept / TARGET_FPFH_POINTS).sqrt() as f32;
    }
    Ok((voxel / fpfh_voxel_factor).max(median_spacing(cloud)?))
}

/// The base voxel for registering `src` to `tgt` when none is given: [`auto_base_voxel`] of
/// each at the pipeline's FPFH factor, the coarser of the two (so that both clouds keep
/// about 5000 FPFH points or fewer).
///
/// # Errors
/// As [`auto_base_voxel`], naming the cloud.
pub fn auto_base_voxel_for_pair(src: &PointCloud, tgt: &PointCloud) -> Result<f32> {
    let factor = crate::PipelineConfig::for_base_voxel(1.0, 0).fpfh_voxel_factor;
    let src_m = auto_base_voxel(src, factor).map_err(|e| e.on("source"))?;
    Ok(src_m.max(auto_base_voxel(tgt, factor).map_err(|e| e.on("target"))?))
}

/// Median distance from a point to its nearest neighbour, over at most 2000 evenly spread
/// points.
fn median_spacing(cloud: &PointCloud) -> Result<f32> {
    let tree = KdTree3::new(cloud.positions())?;
    let step = (cloud.len() / 2000).max(1);
    let mut spacing: Vec<f32> = cloud
        .positions()
        .iter()
        .step_by(step)
        .filter_map(|p| tree.nearest_k(p, 2).get(1).map(|n| n.distance_sq.sqrt()))
        .collect();
    if spacing.is_empty() {
        return Err(Error::Input("cannot choose a voxel size from a single point".into()));
    }
    let mid = spacing.len() / 2;
    Ok(*spacing.select_nth_unstable_by(mid, f32::total_cmp).1)
}

#[cfg(test)]
mod tests {
    use msreg_geometry::synthetic::demo_pair;
    use nalgebra::Point3;

    use super::*;

    #[test]
    fn targets_five_thousand_fpfh_points() {
        let pair = demo_pair(1).unwrap();
        let base = auto_base_voxel(&pair.tgt, 2.0).unwrap();
        let kept = voxelize(&pair.tgt, 2.0 * base, VoxelMode::Representative).unwrap().cloud.len();
        assert!((3000..8000).contains(&kept), "voxel {base} keeps {kept}");
    }

    #[test]
    fn never_finer_than_the_point_spacing() {
        // 400 points 10 cm apart: the count target alone would ask for a far finer grid.
        let grid: Vec<Point3<f32>> = (0..400)
            .map(|i| Point3::new((i % 20) as f32 * 0.1, (i / 20) as f32 * 0.1, 0.0))
            .collect();
        let v = auto_base_voxel(&PointCloud::new(grid), 2.0).unwrap();
        assert!(v >= 0.099, "voxel {v}");
    }

    #[test]
    fn rejects_degenerate_clouds() {
        assert!(auto_base_voxel(&PointCloud::default(), 2.0).is_err());
        assert!(auto_base_voxel(&PointCloud::new(vec![Point3::origin(); 5]), 2.0).is_err());
    }
}
