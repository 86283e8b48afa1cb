//! Rulebooks (kernel maps): for every kernel offset, which input row feeds which output row.
//!
//! A map is always stored in the direction of the *forward* convolution, from the input set
//! (finer or equal) to the output set: for offset `δ` it holds the pairs `(i, o)` with
//! `coord_in[i] = coord_out[o] + δ`. A transposed convolution uses the same map with the roles
//! swapped (SPEC §1.4), so the encoder's map is built once and reused by the decoder.
//!
//! Construction is a merge-join per offset: both key vectors are sorted, and adding the
//! packed offset to every output key keeps that vector sorted, so one linear pass finds all
//! matches. The pairs of one offset therefore come out sorted by output row *and* by input
//! row, which lets the convolution kernels give every thread a contiguous block of rows.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use rayon::prelude::*;

use crate::coords::{CoordSet, offset_key_delta};
use crate::error::{Error, Result};

/// The kernel offsets of a `kernel_size³` kernel on a tensor of stride `tensor_stride`, in
/// torchsparse v1.2's flat-index order (`KernelRegion`): per axis `-(k/2)+1 ..= k/2` for even
/// `k` and `-(k/2) ..= k/2` for odd `k`; odd kernels run x fastest, then y, then z (SPEC §1.4),
/// even kernels z fastest, then y, then x. Kernel 2 is `{0, 1}` per axis, which makes
/// kernel 2 / stride 2 tile each coarse cell exactly. Offsets are in finest-voxel units
/// (multiplied by the tensor stride).
pub fn kernel_offsets(kernel_size: usize, tensor_stride: u32) -> Vec<[i32; 3]> {
    let k = kernel_size as i32;
    let ts = tensor_stride as i32;
    let lo = if k % 2 == 1 { -(k / 2) } else { -(k / 2) + 1 };
    let axis: Vec<i32> = (lo..=k / 2).collect();
    let mut out = Vec::with_capacity(kernel_size.pow(3));
    for &outer in &axis {
        for &middle in &axis {
            for &inner in &axis {
                out.push(if k % 2 == 1 {
                    [inner * ts, middle * ts, outer * ts]
                } else {
                    [outer * ts, middle * ts, inner * ts]
                });
            }
        }
    }
    out
}

/// The matches of one kernel offset; both vectors are ascending and of equal length.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OffsetPairs {
    /// Rows of the input (finer) set.
    pub in_rows: Vec<u32>,
    /// Rows of the output (coarser or equal) set, `out_rows[j]` matched with `in_rows[j]`.
    pub out_rows: Vec<u32>,
}

impl OffsetPairs {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.in_rows.len()
    }

    /// Whether no input voxel matched at this offset.
    pub fn is_empty(&self) -> bool {
        self.in_rows.is_empty()
    }
}

/// A rulebook from an input coordinate set to an output set for one kernel.
#[derive(Debug)]
pub struct KernelMap {
    kernel_size: usize,
    offsets: Vec<[i32; 3]>,
    pairs: Vec<OffsetPairs>,
    n_in: usize,
    n_out: usize,
}

impl KernelMap {
    /// Builds the map of a `kernel_size³` kernel at `tensor_stride` (the input's stride) from
    /// `input` to `output`: pairs `(i, o)` with `input[i] = output[o] + δ` for every offset
    /// `δ` of [`kernel_offsets`].
    ///
    /// Submanifold maps pass the same set twice; strided maps pass the downsampled set
    /// ([`CoordSet::downsample`]) as `output`. Offsets run in parallel with rayon.
    ///
    /// # Errors
    /// [`Error::Unsupported`] for kernel size 0 or offsets beyond
    /// [`MAX_OFFSET`](crate::coords::MAX_OFFSET).
    pub fn build(
        input: &CoordSet,
        output: &CoordSet,
        kernel_size: usize,
        tensor_stride: u32,
    ) -> Result<Self> {
        if kernel_size == 0 || tensor_stride == 0 {
            return Err(Error::Unsupported {
                op: "KernelMap::build",
                detail: format!("kernel size {kernel_size}, tensor stride {tensor_stride}"),
            });
        }
        let offsets = kernel_offsets(kernel_size, tensor_stride);
        let deltas = offsets.iter().map(|&o| offset_key_delta(o)).collect::<Result<Vec<_>>>()?;
        let pairs = deltas
            .par_iter()
            .map(|&delta| merge_join(input.keys(), output.keys(), delta))
            .collect();
        Ok(Self { kernel_size, offsets, pairs, n_in: input.len(), n_out: output.len() })
    }

    /// Kernel edge length.
    pub fn kernel_size(&self) -> usize {
        self.kernel_size
    }

    /// Number of kernel offsets (`kernel_size³`), the leading dimension of the weight.
    pub fn num_offsets(&self) -> usize {
        self.offsets.len()
    }

    /// The offsets in flat-index order, in finest-voxel units.
    pub fn offsets(&self) -> &[[i32; 3]] {
        &self.offsets
    }

    /// The pairs of every offset, in flat-index order.
    pub fn pairs(&self) -> &[OffsetPairs] {
        &self.pairs
    }

    /// Total number of (input, output, offset) matches.
    pub fn num_pairs(&self) -> usize {
        self.pairs.iter().map(OffsetPairs::len).sum()
    }

    /// Rows of the input set.
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    /// Rows of the output set.
    pub fn n_out(&self) -> usize {
        self.n_out
    }
}

/// All `(i, o)` with `input[i] == output[o] + delta` (wrapping key add, exact by
/// construction of the keys), both ascending.
fn merge_join(input: &[u64], output: &[u64], delta: u64) -> OffsetPairs {
    let mut pairs = OffsetPairs::default();
    let mut i = 0usize;
    for (o, &out_key) in output.iter().enumerate() {
        let target = out_key.wrapping_add(delta);
        // Galloping would help for very unequal sizes; sets here are within 8× of each other.
        while i < input.len() && input[i] < target {
            i += 1;
        }
        if i == input.len() {
            break;
        }
        if input[i] == target {
            pairs.in_rows.push(i as u32);
            pairs.out_rows.push(o as u32);
            i += 1;
        }
    }
    pairs
}

/// Identity of a cached kernel map: the forward convolution it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MapKey {
    /// [`CoordSet::id`] of the input (finer) set.
    pub input_id: u64,
    /// Kernel edge length.
    pub kernel_size: usize,
    /// Tensor stride of the input set.
    pub tensor_stride: u32,
    /// Convolution stride (1 for submanifold).
    pub conv_stride: u32,
}

/// Kernel maps and coordinate sets shared by every tensor derived from one input.
///
/// Holds the coordinate set of each tensor stride (so a transposed convolution finds the
/// finer set it maps back onto, SPEC §1.4) and every kernel map built so far. Thread-safe;
/// the lock is held only for look-ups and inserts, never while building.
#[derive(Debug, Default)]
pub struct KernelMapCache {
    maps: Mutex<HashMap<MapKey, Arc<KernelMap>>>,
    coords_by_stride: Mutex<HashMap<u32, Arc<CoordSet>>>,
}

impl KernelMapCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The map for `key`, built with `build` on the first request.
    ///
    /// Two threads asking at once may both build; the first insert wins and both get it.
    ///
    /// # Errors
    /// Whatever `build` returns.
    pub fn get_or_build(
        &self,
        key: MapKey,
        build: impl FnOnce() -> Result<KernelMap>,
    ) -> Result<Arc<KernelMap>> {
        if let Some(m) = self.maps.lock().unwrap_or_else(PoisonError::into_inner).get(&key) {
            return Ok(Arc::clone(m));
        }
        let built = Arc::new(build()?);
        let mut maps = self.maps.lock().unwrap_or_else(PoisonError::into_inner);
        Ok(Arc::clone(maps.entry(key).or_insert(built)))
    }

    /// The coordinate set registered for `tensor_stride`, if any.
    pub fn coords_at(&self, tensor_stride: u32) -> Option<Arc<CoordSet>> {
        self.coords_by_stride
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&tensor_stride)
            .cloned()
    }

    /// Registers `coords` as the set of `tensor_stride` unless one is registered already;
    /// returns the registered set.
    pub fn register_coords(&self, tensor_stride: u32, coords: Arc<CoordSet>) -> Arc<CoordSet> {
        let mut by_stride = self.coords_by_stride.lock().unwrap_or_else(PoisonError::into_inner);
        Arc::clone(by_stride.entry(tensor_stride).or_insert(coords))
    }

    /// Number of kernel maps built so far.
    pub fn num_maps(&self) -> usize {
        self.maps.lock().unwrap_or_else(PoisonError::into_inner).len()
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::coords::VoxelCoord;

    #[test]
    fn offsets_follow_torchsparse_order_for_odd_and_even_kernels() {
        let o = kernel_offsets(3, 2);
        assert_eq!(o.len(), 27);
        assert_eq!(o[0], [-2, -2, -2]);
        assert_eq!(o[1], [0, -2, -2]);
        assert_eq!(o[3], [-2, 0, -2]);
        assert_eq!(o[9], [-2, -2, 0]);
        assert_eq!(o[13], [0, 0, 0]);
        // The SPEC's flat index formula.
        for (idx, off) in o.iter().enumerate() {
            let [x, y, z] = off.map(|v| v / 2 + 1);
            assert_eq!(idx as i32, (z * 3 + y) * 3 + x);
        }
        // Even kernels: z fastest (torchsparse v1.2 `KernelRegion`, region type 0).
        let k2 = [
            [0, 0, 0],
            [0, 0, 1],
            [0, 1, 0],
            [0, 1, 1],
            [1, 0, 0],
            [1, 0, 1],
            [1, 1, 0],
            [1, 1, 1],
        ];
        assert_eq!(kernel_offsets(2, 1), k2);
        let k4 = kernel_offsets(4, 1);
        assert_eq!((k4[0], k4[1], k4[63]), ([-1, -1, -1], [-1, -1, 0], [2, 2, 2]));
        assert_eq!(kernel_offsets(1, 4), vec![[0, 0, 0]]);
    }

    fn random_set(rng: &mut ChaCha8Rng, n: usize, extent: i32) -> Arc<CoordSet> {
        let mut cs: Vec<VoxelCoord> = (0..n)
            .map(|_| {
                VoxelCoord::new(
                    rng.random_range(0..2),
                    rng.random_range(-extent..extent),
                    rng.random_range(-extent..extent),
                    rng.random_range(-extent..extent),
                )
            })
            .collect();
        cs.sort();
        cs.dedup();
        CoordSet::from_coords(&cs).unwrap().0
    }

    fn brute_force(input: &CoordSet, output: &CoordSet, k: usize, ts: u32) -> Vec<OffsetPairs> {
        kernel_offsets(k, ts)
            .iter()
            .map(|off| {
                let mut p = OffsetPairs::default();
                for o in 0..output.len() {
                    let c = output.coord(o).unwrap();
                    let n = VoxelCoord::new(c.batch, c.x + off[0], c.y + off[1], c.z + off[2]);
                    if let Some(i) = input.find(n) {
                        p.in_rows.push(i as u32);
                        p.out_rows.push(o as u32);
                    }
                }
                p
            })
            .collect()
    }

    #[test]
    fn merge_join_matches_brute_force_for_submanifold_and_strided_maps() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &(k, ts) in &[(1usize, 1u32), (2, 1), (3, 1), (5, 1), (3, 2), (2, 4)] {
            let set = random_set(&mut rng, 300, 6);
            let set = if ts == 1 { set } else { set.downsample(ts).unwrap() };
            let sub = KernelMap::build(&set, &set, k, ts).unwrap();
            assert_eq!(sub.pairs(), brute_force(&set, &set, k, ts).as_slice(), "subm k{k} ts{ts}");
            let coarse = set.downsample(2 * ts).unwrap();
            let strided = KernelMap::build(&set, &coarse, k, ts).unwrap();
            assert_eq!(strided.pairs(), brute_force(&set, &coarse, k, ts).as_slice());
            for p in strided.pairs() {
                assert!(p.in_rows.windows(2).all(|w| w[0] < w[1]));
                assert!(p.out_rows.windows(2).all(|w| w[0] < w[1]));
            }
        }
    }

    #[test]
    fn cache_returns_the_same_map_and_keeps_the_first_coordinate_set() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let set = random_set(&mut rng, 50, 4);
        let cache = KernelMapCache::new();
        let key = MapKey { input_id: set.id(), kernel_size: 3, tensor_stride: 1, conv_stride: 1 };
        let a = cache.get_or_build(key, || KernelMap::build(&set, &set, 3, 1)).unwrap();
        let b = cache.get_or_build(key, || panic!("must not rebuild")).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(cache.num_maps(), 1);
        let first = cache.register_coords(1, Arc::clone(&set));
        let other = random_set(&mut rng, 10, 4);
        let again = cache.register_coords(1, other);
        assert!(Arc::ptr_eq(&first, &again));
        assert!(cache.coords_at(2).is_none());
    }
}
