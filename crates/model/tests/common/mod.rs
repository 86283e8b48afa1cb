//! Small synthetic inputs shared by the integration tests.

#![allow(dead_code)]

use msreg_geometry::ports::TrainingPair;
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_geometry::{Correspondence, PointCloud};
use msreg_model::ModelConfig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A CPU-sized model: eighth width, two grids.
pub(crate) fn tiny_config() -> ModelConfig {
    ModelConfig {
        name: "tiny".into(),
        grid_sizes_m: vec![0.08, 0.16],
        shared_weights: true,
        width: 0.125,
        descriptor_dim: 32,
        fpfh_input: None,
    }
}

/// One synthetic room scan, voxel-downsampled to `voxel_m`.
pub(crate) fn room_scan(voxel_m: f32) -> PointCloud {
    let pair = demo_pair(3).unwrap();
    voxelize(&pair.tgt, voxel_m, VoxelMode::Representative).unwrap().cloud
}

/// `cloud` and a rigidly moved copy (20° about z, 30 cm), every point its own positive.
pub(crate) fn moved_copy_pair(cloud: &PointCloud) -> TrainingPair {
    moved_copy_pair_by(cloud, 20.0)
}

/// `cloud` and a copy rotated by `angle_deg` about z and shifted by 33 cm (not a multiple of
/// any test grid, so the two voxelisations differ), every point its own positive.
pub(crate) fn moved_copy_pair_by(cloud: &PointCloud, angle_deg: f64) -> TrainingPair {
    let t = Isometry3::from_parts(
        Translation3::new(0.33, -0.11, 0.05),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle_deg.to_radians()),
    );
    let positives = (0..cloud.len() as u32).map(|i| Correspondence { src: i, tgt: i }).collect();
    TrainingPair {
        src: cloud.clone(),
        tgt: cloud.transformed(&t),
        positives,
        t_tgt_from_src: Some(t),
    }
}

/// Procedural shape `seed` (1–4 primitives) sampled with 4000 points, scaled to fit a 1 m
/// sphere and voxel-downsampled to `voxel_m`: an irregular object whose points have distinct
/// surroundings.
pub(crate) fn shape_cloud(seed: u64, voxel_m: f32) -> PointCloud {
    let mesh = msreg_udge::sources::procedural_shape(seed).unwrap();
    let cloud = msreg_io::sample_surface(&mesh, 4000, seed).unwrap();
    let c = cloud.centroid().unwrap().cast::<f32>();
    let r = cloud.positions().iter().map(|p| (p - c).norm()).fold(0f32, f32::max);
    let scaled = PointCloud::new(cloud.positions().iter().map(|p| ((p - c) / r).into()).collect());
    voxelize(&scaled, voxel_m, VoxelMode::Representative).unwrap().cloud
}
