//! `GridSampling3D` (../shared/SPEC.md §3.3) with id tracking.

use msreg_geometry::voxel::{VoxelMode, voxelize};
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use super::{Transform, non_empty};
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// What a voxel keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GridMode {
    /// The mean position (and normal, colour) of its points; the id is the
    /// representative's, so positions move by up to a voxel from the tracked point.
    Mean,
    /// One of its points, picked uniformly at random, unchanged (the reference shuffles and
    /// keeps one): positions stay exact.
    Last,
}

/// One point per occupied voxel of side `voxel_m` (keys `round(p / voxel_m)`, ties to even).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSampling {
    voxel_m: f32,
    mode: GridMode,
}

impl GridSampling {
    /// A grid of `voxel_m` metres.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] unless `voxel_m` is positive and finite.
    pub fn new(voxel_m: f32, mode: GridMode) -> Result<Self> {
        if !(voxel_m > 0.0 && voxel_m.is_finite()) {
            return Err(invalid("grid.voxel_m", voxel_m, "must be positive and finite"));
        }
        Ok(Self { voxel_m, mode })
    }
}

impl Transform for GridSampling {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        non_empty(&cloud, "GridSampling")?;
        match self.mode {
            GridMode::Mean => {
                let v = voxelize(cloud.cloud(), self.voxel_m, VoxelMode::Mean)?;
                let ids = v.representative.iter().map(|&r| cloud.ids()[r as usize]).collect();
                cloud.replaced(v.cloud, ids)
            }
            GridMode::Last => {
                // `voxelize` keeps the first point of a voxel in input order: shuffling
                // first makes it a uniformly random one.
                let mut order: Vec<u32> = (0..cloud.len() as u32).collect();
                order.shuffle(rng);
                let shuffled = cloud.select(&order)?;
                let v = voxelize(shuffled.cloud(), self.voxel_m, VoxelMode::Representative)?;
                shuffled.select(&v.representative)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use msreg_geometry::voxel::voxel_coord;
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn one_point_per_voxel_with_exact_positions_in_last_mode() {
        let base = uniform_cube(5000, 0.0, 1.0, 8);
        let g = GridSampling::new(0.1, GridMode::Last).unwrap();
        let out = g.apply(base.clone(), &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let keys: HashSet<[i64; 3]> =
            out.cloud().positions().iter().map(|p| voxel_coord(p, 0.1)).collect();
        assert_eq!(keys.len(), out.len(), "two points in one voxel");
        let all: HashSet<[i64; 3]> =
            base.cloud().positions().iter().map(|p| voxel_coord(p, 0.1)).collect();
        assert_eq!(keys, all, "a voxel was lost");
        for (p, &id) in out.cloud().positions().iter().zip(out.ids()) {
            assert_eq!(
                *p,
                base.cloud().positions()[id as usize],
                "the id does not track the point"
            );
        }
        // Another seed picks other representatives.
        let again = g.apply(base, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        let a: HashSet<u32> = out.ids().iter().copied().collect();
        let b: HashSet<u32> = again.ids().iter().copied().collect();
        assert!(a != b);
    }

    #[test]
    fn mean_mode_ids_lie_in_their_voxel() {
        let base = uniform_cube(3000, 0.0, 1.0, 2);
        let g = GridSampling::new(0.2, GridMode::Mean).unwrap();
        let out = g.apply(base.clone(), &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        for (p, &id) in out.cloud().positions().iter().zip(out.ids()) {
            let q = base.cloud().positions()[id as usize];
            assert_eq!(voxel_coord(&q, 0.2), voxel_coord(p, 0.2).map(|v| v), "{p} vs {q}");
        }
        assert!(GridSampling::new(0.0, GridMode::Mean).is_err());
    }
}
