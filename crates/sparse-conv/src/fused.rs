//! The forward (and data-gradient) sparse convolution as one pass per kernel offset for `f32`
//! on AVX2 + FMA CPUs: gathered rows feed the multiply-adds straight from the source
//! tensor, and each finished tile is added into its destination rows from registers.
//!
//! The `gemm` path (`conv_cpu`) copies the gathered rows into a buffer, lets `gemm` pack them
//! and the offset's weight again on every call, writes the product to a second buffer and
//! scatter-adds that: at 54k voxels × 128 channels the gather, the scatter and the packing
//! were a tenth of the forward pass. Here the weight is packed once per call
//! ([`PackedWeight`]) and the only memory traffic besides the multiply-adds is one read of
//! each gathered row and one read-modify-write of each destination row per offset.
//!
//! The micro-kernel is the shape `gemm` uses on AVX2 (6 rows × 16 columns, twelve 8-lane
//! accumulators, one broadcast per row and two weight loads per input channel). On CPUs with
//! AVX-512, `gemm`'s 16-lane kernels are faster than this one, so [`Avx2Fma::detect`] leaves
//! them to it.
#![allow(unsafe_code, reason = "AVX2/FMA intrinsics behind runtime detection; raw row pointers")]

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps,
    _mm256_setzero_ps, _mm256_storeu_ps,
};

/// Output columns per micro-kernel call: two 8-lane vectors.
pub(crate) const PANEL: usize = 16;

/// Pairs (destination rows) per micro-kernel call: 12 accumulators + 2 weight vectors + 1
/// broadcast fill 15 of the 16 vector registers.
const TILE_ROWS: usize = 6;

/// One 64-byte line of a weight panel: a panel row is exactly one cache line.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; PANEL]);

/// The weights `(offsets, c_src, c_dst)` re-laid for the micro-kernel: per offset, per panel
/// of [`PANEL`] output columns, `c_src` lines of that panel's columns, zero past `c_dst`.
pub(crate) struct PackedWeight {
    lines: Vec<Line>,
    c_src: usize,
    c_dst: usize,
    panels: usize,
}

impl PackedWeight {
    /// Packs `weight`, row-major `(offsets, c_src, c_dst)`; with `transposed`, packs every
    /// offset's transpose instead (`weight` is then `(offsets, c_dst, c_src)`), which is the
    /// data gradient's weight.
    ///
    /// # Panics
    /// If `weight` does not hold `offsets · c_src · c_dst` values.
    pub(crate) fn new(
        weight: &[f32],
        offsets: usize,
        c_src: usize,
        c_dst: usize,
        transposed: bool,
    ) -> Self {
        assert_eq!(weight.len(), offsets * c_src * c_dst, "PackedWeight: weight size");
        let panels = c_dst.div_ceil(PANEL);
        let mut lines = vec![Line([0.0; PANEL]); offsets * panels * c_src];
        let w_len = c_src * c_dst;
        if w_len == 0 {
            return Self { lines, c_src, c_dst, panels };
        }
        for (offset_lines, w_k) in lines.chunks_mut(panels * c_src).zip(weight.chunks(w_len)) {
            for (p, panel) in offset_lines.chunks_mut(c_src).enumerate() {
                let j0 = p * PANEL;
                let width = (c_dst - j0).min(PANEL);
                for (i, line) in panel.iter_mut().enumerate() {
                    let line = &mut line.0[..width];
                    if transposed {
                        for (lane, v) in line.iter_mut().enumerate() {
                            *v = w_k[(j0 + lane) * c_src + i];
                        }
                    } else {
                        line.copy_from_slice(&w_k[i * c_dst + j0..][..width]);
                    }
                }
            }
        }
        Self { lines, c_src, c_dst, panels }
    }

    /// The `c_src` lines of panel `p` of offset `k`.
    fn panel(&self, k: usize, p: usize) -> &[Line] {
        let start = (k * self.panels + p) * self.c_src;
        &self.lines[start..start + self.c_src]
    }
}

/// Proof that the CPU has AVX2 and FMA and no AVX-512: only [`Avx2Fma::detect`] makes one,
/// so holding it makes the kernels safe to call.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2Fma(());

impl Avx2Fma {
    /// `Some` on an x86-64 CPU with AVX2 and FMA but without AVX-512F (where `gemm`'s
    /// AVX-512 kernels are the faster choice); `None` elsewhere.
    pub(crate) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("fma") && !has!("avx512f") {
                return Some(Self(()));
            }
        }
        None
    }

    /// The same proof on any CPU with AVX2 and FMA, AVX-512 or not: the tests run the kernel
    /// on every machine that can, not only where the convolution picks it.
    #[cfg(test)]
    pub(crate) fn detect_any() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("fma") {
                return Some(Self(()));
            }
        }
        None
    }

    /// `dst[scatter[j] - row0] += src[gather[j]] · W_k` for every pair `j` of one offset,
    /// with `W_k` offset `k` of `weight`; `src` and `dst` are row-major, as wide as the
    /// weight's input and output channels.
    ///
    /// A destination row may appear more than once (the adds then happen one after the
    /// other), though kernel maps never repeat one within an offset.
    ///
    /// # Panics
    /// If `gather` and `scatter` differ in length, or a row lies outside `src` or `dst`
    /// (a caller bug): every row is bounds-checked before the kernel reads or writes it.
    #[allow(clippy::too_many_arguments, reason = "one gather-multiply-scatter step")]
    pub(crate) fn accumulate_offset(
        self,
        dst: &mut [f32],
        row0: usize,
        src: &[f32],
        gather: &[u32],
        scatter: &[u32],
        weight: &PackedWeight,
        k: usize,
    ) {
        assert_eq!(gather.len(), scatter.len(), "accumulate_offset: pair sides");
        if weight.c_dst == 0 || gather.is_empty() {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `self` exists only where `detect` found AVX2 and FMA.
        unsafe {
            accumulate_offset_avx2(dst, row0, src, gather, scatter, weight, k);
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("Avx2Fma is never constructed off x86-64");
    }
}

/// Where row `row` of a row-major matrix `width` wide starts, if the whole row lies inside
/// `len` elements. Checked arithmetic throughout: a wrapped row index must fail here, never
/// reach a pointer.
fn row_start(row: usize, width: usize, len: usize) -> Option<usize> {
    row.checked_mul(width).filter(|&at| len.checked_sub(width).is_some_and(|last| at <= last))
}

/// Pointers to the rows of one tile, each checked to lie inside its slice.
struct TileRows<const R: usize> {
    src: [*const f32; R],
    dst: [*mut f32; R],
}

impl<const R: usize> TileRows<R> {
    fn new(
        src: &[f32],
        c_src: usize,
        dst: &mut [f32],
        c_dst: usize,
        row0: usize,
        gather: &[u32],
        scatter: &[u32],
    ) -> Self {
        let dst_len = dst.len();
        let dst_ptr = dst.as_mut_ptr();
        Self {
            src: std::array::from_fn(|r| {
                let at = row_start(gather[r] as usize, c_src, src.len());
                assert!(at.is_some(), "accumulate_offset: source row outside the tensor");
                src[at.unwrap_or(0)..][..c_src].as_ptr()
            }),
            dst: std::array::from_fn(|r| {
                let at = (scatter[r] as usize)
                    .checked_sub(row0)
                    .and_then(|d| row_start(d, c_dst, dst_len));
                assert!(at.is_some(), "accumulate_offset: destination row outside the block");
                // SAFETY: `at + c_dst <= dst.len()` (`row_start`), asserted just above.
                unsafe { dst_ptr.add(at.unwrap_or(0)) }
            }),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn accumulate_offset_avx2(
    dst: &mut [f32],
    row0: usize,
    src: &[f32],
    gather: &[u32],
    scatter: &[u32],
    weight: &PackedWeight,
    k: usize,
) {
    let (c_src, c_dst) = (weight.c_src, weight.c_dst);
    let mut j = 0;
    while j < gather.len() {
        let (g, s) = (&gather[j..], &scatter[j..]);
        let rows = g.len().min(TILE_ROWS);
        // One monomorphised tile per row count keeps the accumulators in registers.
        match rows {
            6 => tile::<6>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
            5 => tile::<5>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
            4 => tile::<4>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
            3 => tile::<3>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
            2 => tile::<2>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
            _ => tile::<1>(&TileRows::new(src, c_src, dst, c_dst, row0, g, s), weight, k),
        }
        j += rows;
    }
}

/// All panels of one tile of `R` pairs. The tile's source rows (`R · c_src` floats) stay in
/// L1 across the panels; the offset's packed weight streams from L2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tile<const R: usize>(rows: &TileRows<R>, weight: &PackedWeight, k: usize) {
    let c_dst = weight.c_dst;
    for p in 0..weight.panels {
        let acc = panel_product(rows, weight.panel(k, p));
        let col0 = p * PANEL;
        let width = (c_dst - col0).min(PANEL);
        for (r, acc_r) in acc.iter().enumerate() {
            // SAFETY: `rows.dst[r]` starts a row of `c_dst` floats inside `dst` (checked in
            // `TileRows::new`) and `col0 + width <= c_dst`.
            unsafe {
                let out = rows.dst[r].add(col0);
                if width == PANEL {
                    _mm256_storeu_ps(out, _mm256_add_ps(_mm256_loadu_ps(out), acc_r[0]));
                    let out_hi = out.add(8);
                    _mm256_storeu_ps(out_hi, _mm256_add_ps(_mm256_loadu_ps(out_hi), acc_r[1]));
                } else {
                    let mut lanes = [0.0f32; PANEL];
                    _mm256_storeu_ps(lanes.as_mut_ptr(), acc_r[0]);
                    _mm256_storeu_ps(lanes.as_mut_ptr().add(8), acc_r[1]);
                    for (c, &v) in lanes[..width].iter().enumerate() {
                        *out.add(c) += v;
                    }
                }
            }
        }
    }
}

/// `Σ_i src_r[i] · panel[i]` for the tile's `R` rows: `R × 16` products over the `c_src`
/// input channels, in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn panel_product<const R: usize>(rows: &TileRows<R>, panel: &[Line]) -> [[__m256; 2]; R] {
    let mut acc = [[_mm256_setzero_ps(); 2]; R];
    for (i, line) in panel.iter().enumerate() {
        // SAFETY: `line` is a whole 16-float line, and `i < c_src` indexes inside each
        // source row (`panel.len() == c_src`, rows checked in `TileRows::new`).
        unsafe {
            let w_lo = _mm256_loadu_ps(line.0.as_ptr());
            let w_hi = _mm256_loadu_ps(line.0.as_ptr().add(8));
            for (acc_r, &src_r) in acc.iter_mut().zip(&rows.src) {
                let a = _mm256_broadcast_ss(&*src_r.add(i));
                acc_r[0] = _mm256_fmadd_ps(a, w_lo, acc_r[0]);
                acc_r[1] = _mm256_fmadd_ps(a, w_hi, acc_r[1]);
            }
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain triple loop the kernel must reproduce.
    fn reference(
        dst: &mut [f32],
        row0: usize,
        src: &[f32],
        pairs: (&[u32], &[u32]),
        w_k: &[f32],
        c_src: usize,
        c_dst: usize,
    ) {
        for (&g, &s) in pairs.0.iter().zip(pairs.1) {
            for j in 0..c_dst {
                let v: f32 =
                    (0..c_src).map(|i| src[g as usize * c_src + i] * w_k[i * c_dst + j]).sum();
                dst[(s as usize - row0) * c_dst + j] += v;
            }
        }
    }

    #[test]
    fn matches_the_triple_loop_for_every_tile_and_panel_shape() {
        let Some(isa) = Avx2Fma::detect_any() else {
            println!("skipped: this CPU has no AVX2 + FMA");
            return;
        };
        // Pair counts around the 6-row tile, widths around the 16-column panel, and a
        // repeated destination row (the adds then happen one after the other).
        for (c_src, c_dst) in [(1, 1), (3, 16), (16, 5), (7, 33), (32, 32), (128, 128)] {
            for pairs in [1usize, 5, 6, 7, 13, 40] {
                let (n_src, n_dst, row0, offsets) = (50usize, 60usize, 10usize, 2usize);
                let src: Vec<f32> =
                    (0..n_src * c_src).map(|v| ((v * 37 % 101) as f32 - 50.0) / 50.0).collect();
                let weight: Vec<f32> = (0..offsets * c_src * c_dst)
                    .map(|v| ((v * 53 % 97) as f32 - 48.0) / 48.0)
                    .collect();
                let gather: Vec<u32> = (0..pairs).map(|j| (j * 7 % n_src) as u32).collect();
                let mut scatter: Vec<u32> =
                    (0..pairs).map(|j| (row0 + j * 11 % (n_dst - row0)) as u32).collect();
                if pairs > 2 {
                    scatter[2] = scatter[0];
                }
                let k = offsets - 1;
                let w_k = &weight[k * c_src * c_dst..];
                let start: Vec<f32> =
                    (0..(n_dst - row0) * c_dst).map(|v| v as f32 * 0.01).collect();
                let mut want = start.clone();
                reference(&mut want, row0, &src, (&gather, &scatter), w_k, c_src, c_dst);
                let mut got = start.clone();
                let packed = PackedWeight::new(&weight, offsets, c_src, c_dst, false);
                isa.accumulate_offset(&mut got, row0, &src, &gather, &scatter, &packed, k);
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
                        "{c_src}→{c_dst}, {pairs} pairs, element {i}: {g} vs {w}"
                    );
                }
            }
        }
    }

    #[test]
    fn rows_outside_the_tensors_panic_before_any_access() {
        let Some(isa) = Avx2Fma::detect_any() else {
            println!("skipped: this CPU has no AVX2 + FMA");
            return;
        };
        let (c, row0) = (4, 10);
        let packed = PackedWeight::new(&[0.5; 16], 1, c, c, false);
        let src = vec![1.0f32; 3 * c];
        let run = |gather: u32, scatter: u32| {
            std::panic::catch_unwind(|| {
                let mut dst = vec![0.0f32; 2 * c];
                isa.accumulate_offset(&mut dst, row0, &src, &[gather], &[scatter], &packed, 0);
                dst
            })
        };
        assert_eq!(run(2, 11).ok(), Some(vec![0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 2.0]));
        assert!(run(3, 11).is_err(), "source row past the end");
        assert!(run(u32::MAX, 11).is_err(), "source row whose start overflows");
        assert!(run(0, 9).is_err(), "destination row below the block");
        assert!(run(0, 12).is_err(), "destination row past the block");
    }

    #[test]
    fn packs_the_transposed_weight_as_the_transpose() {
        // The data gradient's weight is stored (offsets, c_dst, c_src).
        let (offsets, c_src, c_dst) = (3, 5, 19);
        let w: Vec<f32> = (0..offsets * c_dst * c_src).map(|v| v as f32).collect();
        // Transposing every offset by hand, then packing plainly, gives the same lines.
        let mut w_t = Vec::with_capacity(w.len());
        for k in 0..offsets {
            for i in 0..c_src {
                w_t.extend((0..c_dst).map(|j| w[k * c_dst * c_src + j * c_src + i]));
            }
        }
        let direct = PackedWeight::new(&w_t, offsets, c_src, c_dst, false);
        let via_flag = PackedWeight::new(&w, offsets, c_src, c_dst, true);
        let lines = |p: &PackedWeight| p.lines.iter().flat_map(|l| l.0).collect::<Vec<f32>>();
        assert_eq!(lines(&direct), lines(&via_flag));
        assert_eq!(direct.panel(2, 0)[4].0[7], w_t[2 * c_src * c_dst + 4 * c_dst + 7]);
        // Columns past c_dst are zero: the second panel holds 3 real columns.
        assert!(direct.panel(0, 1).iter().all(|l| l.0[3..].iter().all(|&v| v == 0.0)));
        assert!(direct.panel(0, 1).iter().any(|l| l.0[2] != 0.0));
    }
}
