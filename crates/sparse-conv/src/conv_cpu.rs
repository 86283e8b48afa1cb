//! CPU kernels of the sparse convolution: gather → GEMM → scatter per kernel offset.
//!
//! Every kernel writes disjoint memory per rayon task, so there are no atomics and the
//! result does not depend on the thread count: the forward and data-gradient kernels split
//! the *destination rows* into fixed blocks, and the weight-gradient kernel computes one
//! partial product per (offset, pair chunk) and sums the chunks in a fixed order.

use rayon::prelude::*;

use crate::kernel_map::{KernelMap, OffsetPairs};
use crate::matmul::{MatRef, Scalar, matmul};
use crate::simd::{gather_rows, scatter_add_rows};

/// Destination rows per rayon task. Large enough that each per-offset GEMM has a few
/// hundred rows, small enough to balance 2 threads on ~20k voxels and keep a block's output
/// (rows × 128 channels) in L2.
const ROWS_PER_BLOCK: usize = 256;

/// Destination rows per block of the weight gradient: about 450 pairs per offset on surface
/// data, enough for an efficient `c_in × c_out` GEMM over them, and blocks small enough
/// (19 on a 20k-voxel fragment) that the lanes get nearly equal work.
const ROWS_PER_WEIGHT_BLOCK: usize = 1024;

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

/// `dst[o] = Σ_k Σ_{(s, o) ∈ pairs_k} src[s] · W_k`, with `W` stored `(offsets, c_src, c_dst)`
/// and the pair sides chosen by `transposed` (see [`KernelMap`]). Returns the row-major `n_dst × c_dst` result.
pub(crate) fn gather_gemm_scatter<T: Scalar>(
    map: &KernelMap,
    transposed: bool,
    src: &[T],
    weight: &[T],
    dims: ConvDims,
) -> Vec<T> {
    let ConvDims { c_src, c_dst, n_dst } = dims;
    let mut dst = vec![T::ZERO; n_dst * c_dst];
    if c_dst == 0 || n_dst == 0 {
        return dst;
    }
    let w_len = c_src * c_dst;
    let bounds = block_bounds(map, transposed, ROWS_PER_BLOCK, n_dst.div_ceil(ROWS_PER_BLOCK));
    dst.par_chunks_mut(ROWS_PER_BLOCK * c_dst).enumerate().for_each_init(
        // The product buffer never needs more than one block of rows: no per-offset resize.
        || (Vec::new(), vec![T::ZERO; ROWS_PER_BLOCK * c_dst]),
        |(gather_buf, product_buf), (block, dst_block)| {
            let row0 = block * ROWS_PER_BLOCK;
            for (k, pairs) in map.pairs().iter().enumerate() {
                let (gather, scatter) = roles(pairs, transposed);
                let (lo, hi) = (bounds[k][block], bounds[k][block + 1]);
                if lo == hi {
                    continue;
                }
                let (gather, scatter) = (&gather[lo..hi], &scatter[lo..hi]);
                let m = hi - lo;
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
            }
        },
    );
    dst
}

/// The blocks lane `lane` of `lanes` sums: an even split, lane sizes differing by at most one
/// block. (Ceil-sized lanes left lanes idle, 10 blocks in 8 lanes filled only 5, which capped
/// the 2-thread speed-up of the weight gradient near 1.7×.)
fn lane_blocks(lane: usize, lanes: usize, n_blocks: usize) -> std::ops::Range<usize> {
    lane * n_blocks / lanes..(lane + 1) * n_blocks / lanes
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
    let n_blocks = n_dst.div_ceil(ROWS_PER_WEIGHT_BLOCK);
    let lanes = WEIGHT_GRAD_LANES.min(n_blocks);
    let bounds = block_bounds(map, transposed, ROWS_PER_WEIGHT_BLOCK, n_blocks);
    let partials: Vec<Vec<T>> = (0..lanes)
        .into_par_iter()
        .map(|lane| {
            let mut acc = vec![T::ZERO; n_offsets * w_len];
            let (mut x_buf, mut dy_buf) = (Vec::new(), Vec::new());
            let blocks = lane_blocks(lane, lanes, n_blocks);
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
    fn lanes_split_the_blocks_evenly_and_completely() {
        for n_blocks in 1..100 {
            let lanes = WEIGHT_GRAD_LANES.min(n_blocks);
            let ranges: Vec<_> = (0..lanes).map(|l| lane_blocks(l, lanes, n_blocks)).collect();
            assert_eq!(ranges[0].start, 0);
            assert_eq!(ranges[lanes - 1].end, n_blocks);
            assert!(ranges.windows(2).all(|w| w[0].end == w[1].start), "{n_blocks}: {ranges:?}");
            let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(*lo >= 1 && hi - lo <= 1, "{n_blocks} blocks: lane sizes {sizes:?}");
        }
    }
}
