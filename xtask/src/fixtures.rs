//! The synthetic fixtures committed under `fixtures/`, defined once so that the generator
//! (`cargo xtask fixtures`) and the golden tests agree.

use msreg_geometry::synthetic::{ScanPair, demo_pair};
use msreg_geometry::voxel::{VoxelMode, voxelize};

/// Seed of `fixtures/synthetic-pair`.
pub const SYNTHETIC_PAIR_SEED: u64 = 11;
/// Its voxel, metres: keeps each file well under 200 KB.
pub const SYNTHETIC_PAIR_VOXEL_M: f32 = 0.04;

/// The demo pair of [`SYNTHETIC_PAIR_SEED`], each scan voxelised (representative points) at
/// [`SYNTHETIC_PAIR_VOXEL_M`].
///
/// # Errors
/// Only if the synthetic scene cannot be scanned (a bug).
pub fn synthetic_pair() -> anyhow::Result<ScanPair> {
    let pair = demo_pair(SYNTHETIC_PAIR_SEED)?;
    let thin = |c| voxelize(c, SYNTHETIC_PAIR_VOXEL_M, VoxelMode::Representative).map(|v| v.cloud);
    Ok(ScanPair {
        src: thin(&pair.src)?,
        tgt: thin(&pair.tgt)?,
        t_tgt_from_src: pair.t_tgt_from_src,
    })
}
