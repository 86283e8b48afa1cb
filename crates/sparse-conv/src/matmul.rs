//! A bounds-checked, single-threaded wrapper around the `gemm` crate's strided GEMM.
//!
//! This is the only module with `unsafe`: `gemm::gemm` takes raw pointers and strides. The
//! wrapper checks, before every call, that the last element each matrix view can touch lies
//! inside its slice, which is everything `gemm` needs to stay in bounds.
#![allow(unsafe_code, reason = "gemm::gemm takes raw pointers; every call is bounds-checked")]

/// Element types our kernels run on (`f32`, `f64`).
pub trait Scalar:
    Copy
    + Send
    + Sync
    + 'static
    + std::ops::AddAssign
    + std::ops::Add<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Sub<Output = Self>
    + PartialOrd
    + Default
    + std::fmt::Debug
{
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// Lossless widening to `f64` (for statistics).
    fn to_f64(self) -> f64;
    /// Rounding conversion from `f64`.
    fn from_f64(v: f64) -> Self;
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(v: f64) -> Self {
        v
    }
}

/// A read-only strided matrix view: element `(r, c)` is `data[r * row_stride + c * col_stride]`.
#[derive(Clone, Copy)]
pub(crate) struct MatRef<'a, T> {
    pub(crate) data: &'a [T],
    pub(crate) row_stride: usize,
    pub(crate) col_stride: usize,
}

impl<'a, T> MatRef<'a, T> {
    /// A row-major view with `cols` contiguous columns per row.
    pub(crate) fn row_major(data: &'a [T], cols: usize) -> Self {
        Self { data, row_stride: cols, col_stride: 1 }
    }

    /// The transpose of a row-major `(rows × cols)` matrix stored in `data`.
    pub(crate) fn row_major_transposed(data: &'a [T], cols: usize) -> Self {
        Self { data, row_stride: 1, col_stride: cols }
    }

    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0
            || cols == 0
            || (rows - 1) * self.row_stride + (cols - 1) * self.col_stride < self.data.len()
    }
}

/// `dst[m × n] (+)= lhs[m × k] · rhs[k × n]`, with `dst` row-major of row stride
/// `dst_row_stride`. Accumulates into `dst` when `accumulate`, overwrites it otherwise.
///
/// # Panics
/// If a view is too short for the given sizes: that is a bug in the caller.
#[allow(clippy::too_many_arguments, reason = "a GEMM has this many sizes and views")]
pub(crate) fn matmul<T: Scalar>(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [T],
    dst_row_stride: usize,
    accumulate: bool,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
) {
    if m == 0 || n == 0 {
        return;
    }
    let dst_fits = (m - 1) * dst_row_stride + n <= dst.len() && dst_row_stride >= n;
    assert!(dst_fits && lhs.fits(m, k) && rhs.fits(k, n), "matmul views out of bounds");
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst[r * dst_row_stride..r * dst_row_stride + n].fill(T::ZERO);
            }
        }
        return;
    }
    // SAFETY: the assert above proves that every index gemm forms — r·rs + c·cs for r < rows,
    // c < cols of each view — lies inside the corresponding slice; `dst` is borrowed mutably
    // and does not alias `lhs` or `rhs` (Rust's borrow rules); the strides fit in isize
    // because they index existing slices. gemm only reads `dst` when `read_dst` is true.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_row_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            T::ONE,
            T::ONE,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// `dst[m × n] = lhs[m × k] · rhs[k × n]`, all row-major and contiguous, on `threads`
/// threads of the current rayon pool: the dense-GEMM ceiling the benchmark compares with.
///
/// # Panics
/// If a slice is shorter than its matrix.
#[cfg(feature = "bench")]
pub(crate) fn dense_matmul_f32(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    lhs: &[f32],
    rhs: &[f32],
    threads: usize,
) {
    assert!(
        dst.len() >= m * n && lhs.len() >= m * k && rhs.len() >= k * n,
        "dense_matmul_f32 sizes"
    );
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    let parallelism =
        if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    // SAFETY: the assert proves every row-major index (r·cols + c) of the three contiguous
    // matrices lies inside its slice; `dst` is a unique borrow, so nothing aliases it.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_naive_product_with_transposed_views_and_accumulation() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f64> = (0..m * k).map(|v| f64::from(v as u32) * 0.5 - 3.0).collect();
        let bt: Vec<f64> = (0..n * k).map(|v| f64::from(v as u32) * 0.25 - 1.0).collect();
        let mut dst = vec![1.0; m * n];
        matmul(
            m,
            n,
            k,
            &mut dst,
            n,
            true,
            MatRef::row_major(&a, k),
            MatRef::row_major_transposed(&bt, k),
        );
        for r in 0..m {
            for c in 0..n {
                let want: f64 = 1.0 + (0..k).map(|j| a[r * k + j] * bt[c * k + j]).sum::<f64>();
                assert!((dst[r * n + c] - want).abs() < 1e-12);
            }
        }
    }
}
