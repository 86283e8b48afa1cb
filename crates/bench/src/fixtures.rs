//! The synthetic fixtures committed under `fixtures/`, defined once so that the generator
//! (`cargo xtask fixtures`) and the golden tests agree.

use image::RgbImage;
use msreg_geometry::synthetic::{ScanPair, demo_pair};
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_viz::render::{RegistrationView, RenderConfig, render_registration};
use nalgebra::{Isometry3, Vector3};

/// Seed of `fixtures/synthetic-pair`.
pub const SYNTHETIC_PAIR_SEED: u64 = 11;
/// Its voxel, metres: keeps each file well under 200 KB.
pub const SYNTHETIC_PAIR_VOXEL_M: f32 = 0.04;

/// The demo pair of [`SYNTHETIC_PAIR_SEED`], each scan voxelised (representative points) at
/// [`SYNTHETIC_PAIR_VOXEL_M`].
///
/// # Errors
/// Only if the synthetic scene cannot be scanned (a bug).
pub fn synthetic_pair() -> crate::Result<ScanPair> {
    let pair = demo_pair(SYNTHETIC_PAIR_SEED)?;
    let thin = |c| voxelize(c, SYNTHETIC_PAIR_VOXEL_M, VoxelMode::Representative).map(|v| v.cloud);
    Ok(ScanPair {
        src: thin(&pair.src)?,
        tgt: thin(&pair.tgt)?,
        t_tgt_from_src: pair.t_tgt_from_src,
    })
}

/// The golden picture `fixtures/render/synthetic-pair.png`: [`synthetic_pair`] drawn in
/// 200 × 150 panels with an "estimate" 5° and 10 cm off the truth, so that every panel differs.
///
/// # Errors
/// Only if the fixture pair cannot be made or drawn (a bug).
pub fn synthetic_render() -> crate::Result<RgbImage> {
    let pair = synthetic_pair()?;
    let nudge = Isometry3::new(Vector3::new(0.1, 0.0, 0.0), Vector3::z() * 5f64.to_radians());
    let view = RegistrationView {
        src: &pair.src,
        tgt: &pair.tgt,
        t_tgt_from_src_estimate: nudge * pair.t_tgt_from_src,
        t_tgt_from_src_truth: Some(pair.t_tgt_from_src),
        caption: vec!["golden test".into()],
    };
    let config = RenderConfig {
        panel_width_px: 200,
        panel_height_px: 150,
        point_radius_px: 0,
        text_scale: 1,
    };
    Ok(render_registration(&view, &config)?)
}
