//! Choosing a base voxel size from the data when the user gives none.

use msreg_geometry::PointCloud;
use msreg_geometry::voxel::{VoxelMode, voxelize};

/// Points the FPFH-level cloud should have: Open3D's 3DMatch recipe (5 cm FPFH voxels on a
/// 3–4 m fragment) gives about this many, enough for FPFH and small enough for RANSAC.
const TARGET_FPFH_POINTS: f64 = 5000.0;

/// A base voxel size for `cloud` such that, at `fpfh_voxel_factor` times it, the cloud keeps
/// about 5000 points.
///
/// A scanned surface keeps `N(v) ≈ area / v²` voxels, so one trial voxelisation at a
/// hundredth of the bounding-box diagonal predicts the voxel that gives the target count; a
/// second pass corrects for the surface not being flat at that scale.
///
/// # Errors
/// If the cloud is empty or degenerate (all points coincide).
pub fn auto_base_voxel(cloud: &PointCloud, fpfh_voxel_factor: f32) -> anyhow::Result<f32> {
    let (lo, hi) = cloud
        .bounding_box()
        .ok_or_else(|| anyhow::anyhow!("cannot choose a voxel size for an empty cloud"))?;
    let diagonal = (hi - lo).norm();
    anyhow::ensure!(
        diagonal.is_finite() && diagonal > 0.0,
        "cannot choose a voxel size: all points coincide"
    );
    let mut voxel = diagonal / 100.0;
    for _ in 0..2 {
        let kept = voxelize(cloud, voxel, VoxelMode::Representative)?.cloud.len() as f64;
        voxel *= (kept / TARGET_FPFH_POINTS).sqrt() as f32;
    }
    Ok(voxel / fpfh_voxel_factor)
}
