//! CPU kernels of the sparse convolution: gather → GEMM → scatter per kernel offset.
//!
//! The forward and data-gradient passes in `f32` run the fused kernel of [`crate::fused`]
//! where the CPU has AVX2 and FMA but no AVX-512 (6–22 % faster than the `gemm` path on
//! every case of the benchmark, docs/BENCHMARKS.md); `f64`, other CPUs and the weight
//! gradient run gather → `gemm` → scatter.
//!
//! Every kernel writes disjoint memory per rayon task, so there are no atomics and the
//! result does not depend on the thread count: the forward and data-gradient kernels split
//! the *destination rows* into fixed blocks, and the weight-gradient kernel computes one
//! partial product per (offset, pair chunk) and sums the chunks in a fixed order.

use rayon::prelude::*;

use crate::fused::{Avx2Fma, PackedWeight};
use crate::kernel_map::{KernelMap, OffsetPairs};
use crate::matmul::{MatRef, Scalar, matmul};
use crate::simd::{gather_rows, scatter_add_rows};

/// Bounds of [`rows_per_block`]: below 256 rows the per-offset GEMMs get too short to run
/// at speed; above 1024 a block's output (rows × 128 channels, 512 KiB) outgrows L2.
const MIN_ROWS_PER_BLOCK: usize = 256;
const MAX_ROWS_PER_BLOCK: usize = 1024;

/// Blocks a destination is cut into at least (while blocks stay at or above
/// [`MIN_ROWS_PER_BLOCK`]): 16 per thread at 2 threads, so that the last blocks leave no
/// thread idle for long.
const MIN_BLOCKS: usize = 32;

/// Destination rows per rayon task of the forward and data-gradient kernels (and per block of
/// the weight gradient's lanes): as many as possible, for longer per-offset GEMMs (1024 rows
/// instead of 256 made the 128-channel pass on the 19k-voxel fragment 3–8 % faster on one
/// thread), but no fewer than [`MIN_BLOCKS`] blocks (19 blocks of 1024 rows on that fragment
/// cut its 2-thread forward speed-up at 64 channels from 1.94–1.97 to 1.65–1.67). A function of
/// the destination's size only, never of the thread count, so that results do not depend on the
/// thread count.
fn rows_per_block(n_dst: usize) -> usize {
    (n_dst / MIN_BLOCKS).clamp(MIN_ROWS_PER_BLOCK, MAX_ROWS_PER_BLOCK)
}

/// Independent accumulators of the weight gradient: enough to balance a few threads, few
/// enough that the accumulators (`lanes × offsets × c_in × c_out`) stay small.
const WEIGHT_GRAD_LANES: usize = 8;

/// Which side of the pairs is read (gathered) and which is written (scattered).
fn roles(p: &OffsetPairs, transposed: bool) -> (&[u32], &[u32]) {
    if transposed { (&p.out_rows, &p.in_rows) } else { (&p.in_rows, &p.out_rows) }
}

fn is_contiguous_run(rows: &[u32]) -> bool {
    match (rows.first(), rows.last()) {
        (Some(&a), Some(&b)) => (b - a) as usize + 1 == rows.len(),
        _ => false,
    }
}

/// For every offset, where each destination-row block starts in its pair list:
/// pairs `bounds[k][b]..bounds[k][b + 1]` of offset `k` scatter into rows
/// `b · block_rows..(b + 1) · block_rows`.
///
/// One sequential pass per offset. Binary-searching each block's range instead costs a cache
/// miss per probe and was 7 % of the forward pass.
fn block_bounds(
    map: &KernelMap,
    transposed: bool,
    block_rows: usize,
    n_blocks: usize,
) -> Vec<Vec<usize>> {
    map.pairs()
        .par_iter()
        .map(|p| {
            let (_, scatter) = roles(p, transposed);
            let mut bounds = Vec::with_capacity(n_blocks + 1);
            let mut j = 0;
            for b in 0..=n_blocks {
                let row0 = b * block_rows;
                while j < scatter.len() && (scatter[j] as usize) < row0 {
                    j += 1;
                }
                bounds.push(j);
            }
            bounds
        })
        .collect()
}

/// A vector of `len` zeros, written by every thread of the pool. The allocator hands back
/// reused (dirty) memory, so `vec![0; len]` is a memset on one thread: at 54k × 64 it was a
/// serial 14 MB pass in front of every forward and data-gradient call.
fn par_zeroed<T: Scalar>(len: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(len);
    v.par_extend(rayon::iter::repeat_n(T::ZERO, len));
    v
}

/// Copies rows `rows` of the row-major `src` (`cols` wide) into `buf`.
fn gather_into<T: Scalar>(src: &[T], cols: usize, rows: &[u32], buf: &mut Vec<T>) {
    // Reused buffers only grow, so this zero-fills at most once per size.
    if buf.len() < rows.len() * cols {
        buf.resize(rows.len() * cols, T::ZERO);
    }
    gather_rows(buf, src, rows, cols);
}

/// A row-major view of `rows` of `src`, copying only when they are not one contiguous run.
fn rows_view<'a, T: Scalar>(
    src: &'a [T],
    cols: usize,
    rows: &[u32],
    buf: &'a mut Vec<T>,
) -> MatRef<'a, T> {
    if is_contiguous_run(rows) {
        let r0 = rows[0] as usize;
        MatRef::row_major(&src[r0 * cols..(r0 + rows.len()) * cols], cols)
    } else {
        gather_into(src, cols, rows, buf);
        MatRef::row_major(&buf[..rows.len() * cols], cols)
    }
}

/// Sizes of one gather-GEMM-scatter.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvDims {
    /// Channels of the gathered (source) rows.
    pub(crate) c_src: usize,
    /// Channels of the scattered (destination) rows.
    pub(crate) c_dst: usize,
    /// Rows of the destination.
    pub(crate) n_dst: usize,
}

/// How the weight of a [`gather_gemm_scatter`] is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum WeightOrder {
    /// `(offsets, c_src, c_dst)`: the convolution's own weight.
    SrcDst,
    /// `(offsets, c_dst, c_src)`: the forward weight, read by the data gradient.
    DstSrc,
}

/// The element types of the convolution kernels: each may bring a faster kernel than the
/// `gemm` path, which every type has.
pub(crate) trait ConvScalar: Scalar {
    /// [`gather_gemm_scatter`] by this type's own kernel where it has one on this CPU;
    /// `None` leaves the call to the `gemm` path.
    fn fused_gather_scatter(
        _map: &KernelMap,
        _transposed: bool,
        _src: &[Self],
        _weight: &[Self],
        _order: WeightOrder,
        _dims: ConvDims,
    ) -> Option<Vec<Self>> {
        None
    }
}

impl ConvScalar for f64 {}

impl ConvScalar for f32 {
    fn fused_gather_scatter(
        map: &KernelMap,
        transposed: bool,
        src: &[Self],
        weight: &[Self],
        order: WeightOrder,
        dims: ConvDims,
    ) -> Option<Vec<Self>> {
        let isa = Avx2Fma::detect()?;
        let packed = PackedWeight::new(
            weight,
            map.num_offsets(),
            dims.c_src,
            dims.c_dst,
            order == WeightOrder::DstSrc,
        );
        Some(by_destination_blocks(
            map,
            transposed,
            dims,
            |_| (),
            |(), dst_block, row0, k, gather, scatter| {
                isa.accumulate_offset(dst_block, row0, src, gather, scatter, &packed, k);
            },
        ))
    }
}

/// `weight` in the `(offsets, c_src, c_dst)` order, transposing every offset if needed.
/// Transposing the small weight once is cheaper than letting every per-block GEMM pack a
/// transposed view of it.
fn src_dst_weight<'a, T: Scalar>(
    weight: &'a [T],
    order: WeightOrder,
    map: &KernelMap,
    dims: ConvDims,
) -> std::borrow::Cow<'a, [T]> {
    match order {
        // With no channels on a side the weight is empty either way (and `chunks_exact(0)`
        // would panic).
        _ if dims.c_src * dims.c_dst == 0 => std::borrow::Cow::Borrowed(weight),
        WeightOrder::SrcDst => std::borrow::Cow::Borrowed(weight),
        WeightOrder::DstSrc => {
            let (c_src, c_dst) = (dims.c_src, dims.c_dst);
            let mut out = Vec::with_capacity(weight.len());
            for w_k in weight.chunks_exact(c_src * c_dst).take(map.num_offsets()) {
                for i in 0..c_src {
                    out.extend((0..c_dst).map(|j| w_k[j * c_src + i]));
                }
            }
            std::borrow::Cow::Owned(out)
        }
    }
}

/// `dst[o] = Σ_k Σ_{(s, o) ∈ pairs_k} src[s] · W_k`, with the pair sides chosen by
/// `transposed` (see [`KernelMap`]) and `W` stored as `order` says. Returns the row-major
/// `n_dst × c_dst` result. On x86-64 CPUs with AVX2 and FMA but no AVX-512, `f32` runs the
/// fused kernel of [`crate::fused`]; everything else runs gather → `gemm` → scatter.
///
/// # Panics
/// If `weight` does not hold `offsets · c_src · c_dst` values or `src` is shorter than the
/// map's source rows (a caller bug).
pub(crate) fn gather_gemm_scatter<T: ConvScalar>(
    map: &KernelMap,
    transposed: bool,
    src: &[T],
    weight: &[T],
    order: WeightOrder,
    dims: ConvDims,
) -> Vec<T> {
    T::fused_gather_scatter(map, transposed, src, weight, order, dims).unwrap_or_else(|| {
        gemm_gather_scatter(map, transposed, src, &src_dst_weight(weight, order, map, dims), dims)
    })
}

/// The destination of a [`gather_gemm_scatter`], zero-filled, with `step(state, dst_block,
/// row0, k, gather, scatter)` adding offset `k`'s pairs of each destination block (rows
/// `row0..`) into it: one rayon task per block, all offsets of a block in order, so tasks
/// write disjoint rows. Each task's `state` comes from `new_state(block_rows)`.
fn by_destination_blocks<T: Scalar, S>(
    map: &KernelMap,
    transposed: bool,
    dims: ConvDims,
    new_state: impl Fn(usize) -> S + Sync + Send,
    step: impl Fn(&mut S, &mut [T], usize, usize, &[u32], &[u32]) + Sync + Send,
) -> Vec<T> {
    let ConvDims { c_dst, n_dst, .. } = dims;
    let mut dst = par_zeroed(n_dst * c_dst);
    if c_dst == 0 || n_dst == 0 {
        return dst;
    }
    let block_rows = rows_per_block(n_dst);
    let bounds = block_bounds(map, transposed, block_rows, n_dst.div_ceil(block_rows));
    dst.par_chunks_mut(block_rows * c_dst).enumerate().for_each_init(
        || new_state(block_rows),
        |state, (block, dst_block)| {
            let row0 = block * block_rows;
            for (k, pairs) in map.pairs().iter().enumerate() {
                let (gather, scatter) = roles(pairs, transposed);
                let (lo, hi) = (bounds[k][block], bounds[k][block + 1]);
                if lo < hi {
                    step(state, dst_block, row0, k, &gather[lo..hi], &scatter[lo..hi]);
                }
            }
        },
    );
    dst
}

/// The `gemm` path of [`gather_gemm_scatter`], with `W` stored `(offsets, c_src, c_dst)`.
fn gemm_gather_scatter<T: Scalar>(
    map: &KernelMap,
    transposed: bool,
    src: &[T],
    weight: &[T],
    dims: ConvDims,
) -> Vec<T> {
    let ConvDims { c_src, c_dst, .. } = dims;
    let w_len = c_src * c_dst;
    by_destination_blocks(
        map,
        transposed,
        dims,
        // The product buffer never needs more than one block of rows: no per-offset resize.
        |block_rows| (Vec::new(), vec![T::ZERO; block_rows * c_dst]),
        |(gather_buf, product_buf), dst_block, row0, k, gather, scatter| {
            let m = gather.len();
            let w_k = MatRef::row_major(&weight[k * w_len..(k + 1) * w_len], c_dst);
            let lhs = rows_view(src, c_src, gather, gather_buf);
            if is_contiguous_run(scatter) {
                // The centre offset of a submanifold map is the identity: accumulate in place.
                let r0 = scatter[0] as usize - row0;
                matmul(m, c_dst, c_src, &mut dst_block[r0 * c_dst..], c_dst, true, lhs, w_k);
            } else {
                let product = &mut product_buf[..m * c_dst];
                matmul(m, c_dst, c_src, product, c_dst, false, lhs, w_k);
                scatter_add_rows(dst_block, product, scatter, row0, c_dst);
            }
        },
    )
}

/// Splits blocks `0..block_pairs.len()` into `lanes` consecutive ranges of about equal pair
/// counts (`block_pairs[b]`: the pairs of block `b` over all offsets): lane `i` starts at the
/// block boundary nearest to `i / lanes` of all pairs, so a lane's pairs differ from the
/// mean by at most one block's. Equal block counts per lane balanced blocks, not work: pair
/// counts differ between blocks (surface density, the scene's border), and a lane with one
/// heavy block more kept the other thread idle.
fn lane_ranges(block_pairs: &[usize], lanes: usize) -> Vec<std::ops::Range<usize>> {
    let total: usize = block_pairs.iter().sum();
    let mut starts = vec![0];
    let (mut b, mut prefix) = (0, 0);
    for lane in 1..lanes {
        let target = lane * total / lanes;
        while b < block_pairs.len() && prefix + block_pairs[b] <= target {
            prefix += block_pairs[b];
            b += 1;
        }
        // `prefix <= target < prefix + block_pairs[b]`: start before or after block `b`,
        // whichever is nearer. Targets grow, so the starts never go back.
        let after = b < block_pairs.len() && 2 * (target - prefix) > block_pairs[b];
        starts.push(if after { b + 1 } else { b });
    }
    starts.push(block_pairs.len());
    starts.windows(2).map(|w| w[0]..w[1]).collect()
}

/// `dW_k = Σ_{(s, d) ∈ pairs_k} x[s]ᵀ · dy[d]`, the weight gradient of
/// [`gather_gemm_scatter`] with `src = x` and `dst`'s gradient `dy`. Returns
/// `(offsets, c_x, c_dy)` row-major.
///
/// Walks destination-row blocks (all offsets of one block before the next), so the rows of
/// `dy` and `x` a block touches stay in cache across its offsets instead of streaming both
/// tensors once per offset. Blocks are split into a fixed number of lanes, each summing into
/// its own accumulator; lanes are added in order, so the result does not depend on the
/// thread count.
pub(crate) fn weight_grad<T: Scalar>(
    map: &KernelMap,
    transposed: bool,
    x: &[T],
    c_x: usize,
    dy: &[T],
    c_dy: usize,
) -> Vec<T> {
    let w_len = c_x * c_dy;
    let n_offsets = map.num_offsets();
    let mut dw = vec![T::ZERO; n_offsets * w_len];
    let n_dst = if transposed { map.n_in() } else { map.n_out() };
    if w_len == 0 || n_dst == 0 {
        return dw;
    }
    // The forward's blocks: 1024 rows each on the 19k-voxel fragment made 19 blocks, so the
    // 8 lanes held 2 or 3 each and 2 threads split them up to 10 : 9; at 593 rows (32 blocks)
    // the 64-channel weight gradient went from 1.89–1.90× to 1.97–1.98× on 2 threads, the
    // same on 1 thread.
    let block_rows = rows_per_block(n_dst);
    let n_blocks = n_dst.div_ceil(block_rows);
    let lanes = WEIGHT_GRAD_LANES.min(n_blocks);
    let bounds = block_bounds(map, transposed, block_rows, n_blocks);
    let block_pairs: Vec<usize> =
        (0..n_blocks).map(|b| bounds.iter().map(|kb| kb[b + 1] - kb[b]).sum()).collect();
    let partials: Vec<Vec<T>> = lane_ranges(&block_pairs, lanes)
        .into_par_iter()
        .map(|blocks| {
            let mut acc = vec![T::ZERO; n_offsets * w_len];
            let (mut x_buf, mut dy_buf) = (Vec::new(), Vec::new());
            for block in blocks {
                for (k, pairs) in map.pairs().iter().enumerate() {
                    let (gather, scatter) = roles(pairs, transposed);
                    let (lo, hi) = (bounds[k][block], bounds[k][block + 1]);
                    if lo == hi {
                        continue;
                    }
                    let xs = rows_view(x, c_x, &gather[lo..hi], &mut x_buf);
                    let dys = rows_view(dy, c_dy, &scatter[lo..hi], &mut dy_buf);
                    let xs_t = MatRef::row_major_transposed(xs.data, c_x);
                    let acc_k = &mut acc[k * w_len..(k + 1) * w_len];
                    matmul(c_x, c_dy, hi - lo, acc_k, c_dy, true, xs_t, dys);
                }
            }
            acc
        })
        .collect();
    dw.par_chunks_mut(w_len).enumerate().for_each(|(k, dw_k)| {
        for part in &partials {
            for (d, &p) in dw_k.iter_mut().zip(&part[k * w_len..(k + 1) * w_len]) {
                *d += p;
            }
        }
    });
    dw
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_long_but_numerous_enough_for_two_threads() {
        // The benchmark's two scenes: the fragment is cut finer than 1024 rows, the large
        // scene gets the longest blocks.
        assert_eq!(rows_per_block(18_977), 593);
        assert_eq!(rows_per_block(53_794), MAX_ROWS_PER_BLOCK);
        for n in [0, 1, 255, 2_000, 8_191, 8_192, 20_000, 32_768, 100_000, 1 << 22] {
            let rows = rows_per_block(n);
            assert!((MIN_ROWS_PER_BLOCK..=MAX_ROWS_PER_BLOCK).contains(&rows), "{n}: {rows}");
            // Fewer than MIN_BLOCKS blocks only where the blocks are already the shortest.
            assert!(n.div_ceil(rows) >= MIN_BLOCKS || rows == MIN_ROWS_PER_BLOCK, "{n}: {rows}");
        }
    }

    #[test]
    fn lanes_cover_the_blocks_in_order_with_balanced_pairs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n_blocks in 1..100 {
            // Equal blocks (the old block-count split's case), then uneven ones with empty
            // blocks among them.
            for uneven in [false, true] {
                let block_pairs: Vec<usize> = (0..n_blocks)
                    .map(|_| if uneven { rng.random_range(0..2000) } else { 700 })
                    .collect();
                let lanes = WEIGHT_GRAD_LANES.min(n_blocks);
                let ranges = lane_ranges(&block_pairs, lanes);
                assert_eq!(ranges.len(), lanes);
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges[lanes - 1].end, n_blocks);
                assert!(ranges.windows(2).all(|w| w[0].end == w[1].start), "{ranges:?}");
                let total: usize = block_pairs.iter().sum();
                let heaviest = *block_pairs.iter().max().unwrap();
                for r in &ranges {
                    let pairs: usize = block_pairs[r.clone()].iter().sum();
                    let mean = total as f64 / lanes as f64;
                    assert!(
                        (pairs as f64 - mean).abs() <= heaviest as f64 + 1.0,
                        "{n_blocks} blocks: lane {r:?} has {pairs} pairs, mean {mean}"
                    );
                }
                if !uneven {
                    assert!(ranges.iter().all(|r| !r.is_empty()), "{ranges:?}");
                }
            }
        }
    }
}
