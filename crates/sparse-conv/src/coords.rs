//! Voxel coordinates packed into sorted `u64` keys.
//!
//! Layout of a key, most significant first: 10 bits of batch index, then 18 bits each of x,
//! y and z, each axis stored with a bias of 2¹⁷. Unsigned key order is therefore the
//! lexicographic order of (batch, x, y, z), so a sorted key vector is a sorted coordinate set
//! and adding the same small offset to every key keeps it sorted (see [`offset_key_delta`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::error::{Error, Result};

const AXIS_BITS: u32 = 18;
const AXIS_MASK: u64 = (1 << AXIS_BITS) - 1;
const AXIS_BIAS: i64 = 1 << (AXIS_BITS - 1);
const BATCH_BITS: u32 = 64 - 3 * AXIS_BITS;

/// Largest kernel offset (in voxels, per axis) that key arithmetic supports.
///
/// Coordinates are kept this far inside the 18-bit range so that `key + offset` can never
/// carry into the neighbouring field.
pub const MAX_OFFSET: i32 = 1 << 12;

/// Exclusive bound on `|x|`, `|y|`, `|z|` of a packable coordinate.
pub const MAX_ABS_COORD: i32 = (1 << (AXIS_BITS - 1)) - MAX_OFFSET;

/// Exclusive upper bound on the batch index of a packable coordinate.
pub const MAX_BATCH: i32 = 1 << BATCH_BITS;

/// One voxel: the index of its cloud in the batch and its integer grid position.
///
/// Coordinates are in units of the finest voxel size (a voxel at tensor stride 4 has
/// coordinates that are multiples of 4), as in torchsparse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VoxelCoord {
    /// Index of the cloud in the batch, `0..MAX_BATCH`.
    pub batch: i32,
    /// x in voxels, `|x| < MAX_ABS_COORD`.
    pub x: i32,
    /// y in voxels, `|y| < MAX_ABS_COORD`.
    pub y: i32,
    /// z in voxels, `|z| < MAX_ABS_COORD`.
    pub z: i32,
}

impl VoxelCoord {
    /// A coordinate from its batch index and grid position.
    pub fn new(batch: i32, x: i32, y: i32, z: i32) -> Self {
        Self { batch, x, y, z }
    }

    fn out_of_range(self) -> Error {
        Error::CoordinateOutOfRange {
            batch: self.batch,
            x: self.x,
            y: self.y,
            z: self.z,
            max_batch: MAX_BATCH,
            max_abs: MAX_ABS_COORD,
        }
    }
}

/// Packs a coordinate into its sortable key.
///
/// # Errors
/// [`Error::CoordinateOutOfRange`] if the batch index or an axis is outside the packable range.
pub fn pack_key(c: VoxelCoord) -> Result<u64> {
    let axis_ok = |v: i32| v > -MAX_ABS_COORD && v < MAX_ABS_COORD;
    if !(0..MAX_BATCH).contains(&c.batch) || !axis_ok(c.x) || !axis_ok(c.y) || !axis_ok(c.z) {
        return Err(c.out_of_range());
    }
    Ok(pack_unchecked(c.batch, c.x, c.y, c.z))
}

fn pack_unchecked(batch: i32, x: i32, y: i32, z: i32) -> u64 {
    // The casts are lossless: the range check above keeps each biased value in 0..2^18.
    let field = |v: i32| (i64::from(v) + AXIS_BIAS) as u64 & AXIS_MASK;
    ((batch as u64) << (3 * AXIS_BITS))
        | (field(x) << (2 * AXIS_BITS))
        | (field(y) << AXIS_BITS)
        | field(z)
}

/// Unpacks a key made by [`pack_key`] (or shifted by [`offset_key_delta`]).
pub fn unpack_key(key: u64) -> VoxelCoord {
    let field = |shift: u32| (((key >> shift) & AXIS_MASK) as i64 - AXIS_BIAS) as i32;
    VoxelCoord {
        batch: (key >> (3 * AXIS_BITS)) as i32,
        x: field(2 * AXIS_BITS),
        y: field(AXIS_BITS),
        z: field(0),
    }
}

/// The value to add (wrapping) to a key to move its voxel by `offset` voxels.
///
/// Exact for every packable coordinate as long as each `|offset[i]| <= MAX_OFFSET`: the
/// shifted axis stays inside its 18-bit field, so no carry or borrow crosses fields.
///
/// # Errors
/// [`Error::Unsupported`] if an offset component exceeds [`MAX_OFFSET`].
pub fn offset_key_delta(offset: [i32; 3]) -> Result<u64> {
    if offset.iter().any(|o| o.abs() > MAX_OFFSET) {
        return Err(Error::Unsupported {
            op: "offset_key_delta",
            detail: format!("kernel offset {offset:?} exceeds ±{MAX_OFFSET} voxels"),
        });
    }
    let delta = (i64::from(offset[0]) << (2 * AXIS_BITS))
        + (i64::from(offset[1]) << AXIS_BITS)
        + i64::from(offset[2]);
    Ok(delta as u64)
}

static NEXT_SET_ID: AtomicU64 = AtomicU64::new(1);

/// A sorted set of distinct voxels: row `r` of every feature matrix on this set belongs to
/// voxel `keys()[r]`.
///
/// Each set gets a process-unique id when it is made; kernel-map caches use it as the
/// identity of the set, so a set is never mutated after construction.
#[derive(Debug)]
pub struct CoordSet {
    id: u64,
    keys: Vec<u64>,
}

impl CoordSet {
    /// Sorts and validates a coordinate list.
    ///
    /// Returns the set and the permutation `order` with `order[row] = index in coords`, so
    /// that features given in input order become `features.index_select(order)`.
    ///
    /// # Errors
    /// [`Error::CoordinateOutOfRange`] for an unpackable coordinate,
    /// [`Error::DuplicateCoordinate`] if a voxel occurs twice, [`Error::Unsupported`] for
    /// more than `u32::MAX` voxels.
    pub fn from_coords(coords: &[VoxelCoord]) -> Result<(Arc<Self>, Vec<u32>)> {
        if u32::try_from(coords.len()).is_err() {
            return Err(Error::Unsupported {
                op: "CoordSet::from_coords",
                detail: format!("{} voxels exceed u32 row indices", coords.len()),
            });
        }
        let mut keyed = coords
            .par_iter()
            .enumerate()
            .map(|(i, &c)| Ok((pack_key(c)?, i as u32)))
            .collect::<Result<Vec<_>>>()?;
        keyed.par_sort_unstable();
        if let Some(w) = keyed.windows(2).find(|w| w[0].0 == w[1].0) {
            let c = unpack_key(w[0].0);
            return Err(Error::DuplicateCoordinate { batch: c.batch, x: c.x, y: c.y, z: c.z });
        }
        let (keys, order) = keyed.into_iter().unzip();
        Ok((Arc::new(Self::from_sorted_unique(keys)), order))
    }

    /// A set from keys that are already strictly increasing and packable.
    ///
    /// # Errors
    /// [`Error::Unsupported`] if `keys` is not strictly increasing or too long.
    pub fn from_sorted_keys(keys: Vec<u64>) -> Result<Arc<Self>> {
        if u32::try_from(keys.len()).is_err() || keys.windows(2).any(|w| w[0] >= w[1]) {
            return Err(Error::Unsupported {
                op: "CoordSet::from_sorted_keys",
                detail: "keys must be strictly increasing and fewer than 2^32".to_string(),
            });
        }
        for &k in &keys {
            pack_key(unpack_key(k))?;
        }
        Ok(Arc::new(Self::from_sorted_unique(keys)))
    }

    fn from_sorted_unique(keys: Vec<u64>) -> Self {
        Self { id: NEXT_SET_ID.fetch_add(1, Ordering::Relaxed), keys }
    }

    /// Process-unique identity of this set (cache key).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether the set has no voxel.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The packed keys, strictly increasing.
    pub fn keys(&self) -> &[u64] {
        &self.keys
    }

    /// The coordinate of row `row`, or `None` past the end.
    pub fn coord(&self, row: usize) -> Option<VoxelCoord> {
        self.keys.get(row).map(|&k| unpack_key(k))
    }

    /// All coordinates in row order.
    pub fn coords(&self) -> Vec<VoxelCoord> {
        self.keys.iter().map(|&k| unpack_key(k)).collect()
    }

    /// The row of voxel `c`, or `None` if it is not in the set (or not packable).
    pub fn find(&self, c: VoxelCoord) -> Option<usize> {
        let key = pack_key(c).ok()?;
        self.keys.binary_search(&key).ok()
    }

    /// Checks that every axis coordinate is a multiple of `tensor_stride`.
    ///
    /// # Errors
    /// [`Error::MisalignedCoordinate`] naming the first offending value.
    pub fn check_aligned(&self, tensor_stride: u32) -> Result<()> {
        let ts = i64::from(tensor_stride.max(1));
        let bad = self.keys.par_iter().find_first(|&&k| {
            let c = unpack_key(k);
            [c.x, c.y, c.z].iter().any(|&v| i64::from(v) % ts != 0)
        });
        match bad {
            None => Ok(()),
            Some(&k) => {
                let c = unpack_key(k);
                let value =
                    [c.x, c.y, c.z].into_iter().find(|&v| i64::from(v) % ts != 0).unwrap_or(c.x);
                Err(Error::MisalignedCoordinate {
                    op: "CoordSet::check_aligned",
                    value,
                    tensor_stride,
                })
            }
        }
    }

    /// The coarser set `{ floor(c / cell) · cell }` (per axis, batch kept), sorted and unique.
    ///
    /// This is torchsparse v1.2's (and MinkowskiEngine's) output set of a strided convolution
    /// with `cell = conv_stride · tensor_stride` (SPEC §1.4).
    ///
    /// # Errors
    /// [`Error::Unsupported`] if `cell` is 0; [`Error::CoordinateOutOfRange`] if a floored
    /// coordinate leaves the packable range.
    pub fn downsample(&self, cell: u32) -> Result<Arc<Self>> {
        if cell == 0 {
            return Err(Error::Unsupported {
                op: "CoordSet::downsample",
                detail: "cell size 0".to_string(),
            });
        }
        let cell = i64::from(cell);
        let floor = |v: i32| -> i64 { i64::from(v).div_euclid(cell) * cell };
        let mut keys = self
            .keys
            .par_iter()
            .map(|&k| {
                let c = unpack_key(k);
                let fl = |v: i32| i32::try_from(floor(v)).unwrap_or(i32::MIN);
                pack_key(VoxelCoord::new(c.batch, fl(c.x), fl(c.y), fl(c.z)))
            })
            .collect::<Result<Vec<_>>>()?;
        // Flooring is monotone per axis but not in packed order, so re-sort.
        keys.par_sort_unstable();
        keys.dedup();
        Ok(Arc::new(Self::from_sorted_unique(keys)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pack_unpack_round_trips_including_negative_and_extreme_values() {
        let m = MAX_ABS_COORD - 1;
        for c in [
            VoxelCoord::new(0, 0, 0, 0),
            VoxelCoord::new(3, -1, 2, -3),
            VoxelCoord::new(MAX_BATCH - 1, m, -m, m),
            VoxelCoord::new(0, -m, -m, -m),
        ] {
            assert_eq!(unpack_key(pack_key(c).unwrap()), c);
        }
    }

    #[test]
    fn pack_rejects_out_of_range() {
        for c in [
            VoxelCoord::new(-1, 0, 0, 0),
            VoxelCoord::new(MAX_BATCH, 0, 0, 0),
            VoxelCoord::new(0, MAX_ABS_COORD, 0, 0),
            VoxelCoord::new(0, 0, -MAX_ABS_COORD, 0),
        ] {
            assert!(matches!(pack_key(c), Err(Error::CoordinateOutOfRange { .. })));
        }
    }

    #[test]
    fn key_order_is_lexicographic_coordinate_order() {
        let mut cs = vec![];
        for b in 0..2 {
            for x in -2..2 {
                for y in -2..2 {
                    for z in -2..2 {
                        cs.push(VoxelCoord::new(b, x, y, z));
                    }
                }
            }
        }
        let mut by_key = cs.clone();
        by_key.sort_by_key(|&c| pack_key(c).unwrap());
        cs.sort();
        assert_eq!(by_key, cs);
    }

    #[test]
    fn offset_delta_moves_a_voxel_exactly() {
        let m = MAX_ABS_COORD - 1;
        for c in [VoxelCoord::new(1, 0, 0, 0), VoxelCoord::new(2, -m, m, -m)] {
            for off in [[1, -1, 0], [-MAX_OFFSET, MAX_OFFSET, -MAX_OFFSET], [0, 0, 7]] {
                let shifted = pack_key(c).unwrap().wrapping_add(offset_key_delta(off).unwrap());
                let d = unpack_key(shifted);
                assert_eq!(
                    (d.batch, d.x, d.y, d.z),
                    (c.batch, c.x + off[0], c.y + off[1], c.z + off[2])
                );
            }
        }
        assert!(offset_key_delta([MAX_OFFSET + 1, 0, 0]).is_err());
    }

    #[test]
    fn from_coords_sorts_returns_permutation_and_rejects_duplicates() {
        let cs = [
            VoxelCoord::new(0, 5, 0, 0),
            VoxelCoord::new(0, -5, 1, 2),
            VoxelCoord::new(1, -9, 0, 0),
        ];
        let (set, order) = CoordSet::from_coords(&cs).unwrap();
        assert_eq!(order, vec![1, 0, 2]);
        assert_eq!(set.coord(0), Some(cs[1]));
        assert_eq!(set.find(cs[2]), Some(2));
        assert_eq!(set.find(VoxelCoord::new(0, 0, 0, 0)), None);
        let dup = [cs[0], cs[1], cs[0]];
        assert!(matches!(
            CoordSet::from_coords(&dup),
            Err(Error::DuplicateCoordinate { x: 5, .. })
        ));
    }

    #[test]
    fn downsample_floors_towards_negative_infinity() {
        let cs = [
            VoxelCoord::new(0, -1, 0, 1),
            VoxelCoord::new(0, -2, 1, 0),
            VoxelCoord::new(0, 3, -3, 2),
            VoxelCoord::new(1, -1, 0, 1),
        ];
        let (set, _) = CoordSet::from_coords(&cs).unwrap();
        let coarse = set.downsample(2).unwrap();
        assert_eq!(
            coarse.coords(),
            vec![
                VoxelCoord::new(0, -2, 0, 0),
                VoxelCoord::new(0, 2, -4, 2),
                VoxelCoord::new(1, -2, 0, 0)
            ]
        );
        assert!(coarse.check_aligned(2).is_ok());
        assert!(set.check_aligned(2).is_err());
        assert_ne!(coarse.id(), set.id());
    }
}
