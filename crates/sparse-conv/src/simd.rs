//! Row gather and scatter-add compiled for the best vector extension the CPU has.
//!
//! The workspace builds for baseline x86-64 (SSE2), where the scatter-add after each GEMM
//! runs 4 lanes wide and took a quarter of the forward pass. The same loop is compiled again
//! inside `#[target_feature]` functions and picked at run time, once per call.
#![allow(unsafe_code, reason = "calling #[target_feature] functions after runtime detection")]

use crate::matmul::Scalar;

/// `dst[(rows[j] - row0) · c ..][..c] += src[j · c ..][..c]` for every `j`.
///
/// # Panics
/// If a row is outside `dst` or `src` is shorter than `rows.len() · c` (a caller bug).
#[inline(always)]
fn scatter_add_plain<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], row0: usize, c: usize) {
    for (j, &r) in rows.iter().enumerate() {
        let r = r as usize - row0;
        let out = &mut dst[r * c..(r + 1) * c];
        for (o, &p) in out.iter_mut().zip(&src[j * c..(j + 1) * c]) {
            *o += p;
        }
    }
}

/// `dst[j · c ..][..c] = src[rows[j] · c ..][..c]` for every `j`.
///
/// Copies in fixed 16-element pieces so the compiler inlines vector moves instead of calling
/// `memcpy` once per (short) row.
#[inline(always)]
fn gather_plain<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], c: usize) {
    const PIECE: usize = 16;
    for (d, &r) in dst.chunks_exact_mut(c).zip(rows) {
        let s = &src[r as usize * c..(r as usize + 1) * c];
        let mut dp = d.chunks_exact_mut(PIECE);
        let mut sp = s.chunks_exact(PIECE);
        for (dd, ss) in (&mut dp).zip(&mut sp) {
            // A constant-length copy: inlined as vector moves, not a memcpy call.
            dd.copy_from_slice(ss);
        }
        for (dd, ss) in dp.into_remainder().iter_mut().zip(sp.remainder()) {
            *dd = *ss;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn gather_avx512<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], c: usize) {
    gather_plain(dst, src, rows, c);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], c: usize) {
    gather_plain(dst, src, rows, c);
}

/// Copies rows `rows` of the row-major `src` (`c` wide) into consecutive rows of `dst`.
///
/// # Panics
/// If a row is outside `src` (a caller bug). `dst` must hold `rows.len() · c` elements;
/// extra elements are left alone.
pub(crate) fn gather_rows<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], c: usize) {
    assert!(dst.len() >= rows.len() * c, "gather_rows: destination too short");
    if c == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the function's only requirement is AVX-512F, detected just above.
            unsafe { gather_avx512(dst, src, rows, c) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the function's only requirement is AVX2, detected just above.
            unsafe { gather_avx2(dst, src, rows, c) };
            return;
        }
    }
    gather_plain(dst, src, rows, c);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn scatter_add_avx512<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], row0: usize, c: usize) {
    scatter_add_plain(dst, src, rows, row0, c);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scatter_add_avx2<T: Scalar>(dst: &mut [T], src: &[T], rows: &[u32], row0: usize, c: usize) {
    scatter_add_plain(dst, src, rows, row0, c);
}

/// Adds row `j` of `src` (`c` wide) into row `rows[j] - row0` of `dst`, for every `j`.
///
/// # Panics
/// If a row is outside `dst` or `src` is too short (a caller bug).
pub(crate) fn scatter_add_rows<T: Scalar>(
    dst: &mut [T],
    src: &[T],
    rows: &[u32],
    row0: usize,
    c: usize,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the function's only requirement is AVX-512F, detected just above.
            unsafe { scatter_add_avx512(dst, src, rows, row0, c) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the function's only requirement is AVX2, detected just above.
            unsafe { scatter_add_avx2(dst, src, rows, row0, c) };
            return;
        }
    }
    scatter_add_plain(dst, src, rows, row0, c);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gathers_rows_of_any_width() {
        for c in [1usize, 3, 16, 17, 64, 70] {
            let src: Vec<f64> = (0..5 * c).map(|v| v as f64).collect();
            let mut dst = vec![-1.0; 3 * c + 1];
            gather_rows(&mut dst, &src, &[4, 0, 2], c);
            let want: Vec<f64> =
                [4, 0, 2].iter().flat_map(|&r| src[r * c..(r + 1) * c].to_vec()).collect();
            assert_eq!(&dst[..3 * c], want.as_slice());
            assert_eq!(dst[3 * c], -1.0);
        }
    }

    #[test]
    fn adds_rows_at_their_offsets() {
        let mut dst = vec![1.0f32; 4 * 3];
        let src: Vec<f32> = (0..6).map(|v| v as f32).collect();
        scatter_add_rows(&mut dst, &src, &[11, 13], 10, 3);
        assert_eq!(dst, vec![1.0, 1.0, 1.0, 1.0, 2.0, 3.0, 1.0, 1.0, 1.0, 4.0, 5.0, 6.0]);
    }
}
