//! CPU kernels of the fused BatchNorm(+ReLU) over the rows of an `N × C` feature matrix.
//!
//! Reductions split the rows into fixed blocks, sum each block in `f64` and add the block
//! sums in block order, so results do not depend on the thread count.

use rayon::prelude::*;

use crate::matmul::Scalar;

/// Rows per reduction / element-wise task.
const ROWS_PER_BLOCK: usize = 1024;

/// Per-channel sums over row blocks: `f(row, acc)` adds one row into the `width · C` block
/// accumulator; blocks are summed in order.
fn reduce_rows<T: Scalar>(
    data: &[T],
    c: usize,
    width: usize,
    f: impl Fn(usize, &mut [f64]) + Sync,
) -> Vec<f64> {
    let n = data.len().checked_div(c).unwrap_or(0);
    let blocks: Vec<Vec<f64>> = (0..n.div_ceil(ROWS_PER_BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut acc = vec![0.0; width * c];
            for row in b * ROWS_PER_BLOCK..((b + 1) * ROWS_PER_BLOCK).min(n) {
                f(row, &mut acc);
            }
            acc
        })
        .collect();
    let mut total = vec![0.0; width * c];
    for b in &blocks {
        for (t, v) in total.iter_mut().zip(b) {
            *t += v;
        }
    }
    total
}

/// Per-channel mean and biased variance (two passes, for accuracy).
pub(crate) fn mean_var<T: Scalar>(x: &[T], c: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len().checked_div(c).unwrap_or(0);
    let inv_n = 1.0 / n.max(1) as f64;
    let sums = reduce_rows(x, c, 1, |row, acc| {
        for (a, v) in acc.iter_mut().zip(&x[row * c..(row + 1) * c]) {
            *a += v.to_f64();
        }
    });
    let mean: Vec<f64> = sums.iter().map(|s| s * inv_n).collect();
    let sq = reduce_rows(x, c, 1, |row, acc| {
        for ((a, v), m) in acc.iter_mut().zip(&x[row * c..(row + 1) * c]).zip(&mean) {
            let d = v.to_f64() - m;
            *a += d * d;
        }
    });
    (mean, sq.iter().map(|s| s * inv_n).collect())
}

/// Per-channel affine map of a normalisation: `y = x · scale + shift`.
pub(crate) struct Affine {
    pub(crate) scale: Vec<f64>,
    pub(crate) shift: Vec<f64>,
}

/// `y = max(0, x · scale + shift)` (or without the `max` when `!relu`).
pub(crate) fn normalize<T: Scalar>(x: &[T], c: usize, affine: &Affine, relu: bool) -> Vec<T> {
    let scale: Vec<T> = affine.scale.iter().map(|&v| T::from_f64(v)).collect();
    let shift: Vec<T> = affine.shift.iter().map(|&v| T::from_f64(v)).collect();
    let mut y = vec![T::ZERO; x.len()];
    if c == 0 {
        return y;
    }
    y.par_chunks_mut(ROWS_PER_BLOCK * c).zip(x.par_chunks(ROWS_PER_BLOCK * c)).for_each(
        |(yb, xb)| {
            for (yr, xr) in yb.chunks_exact_mut(c).zip(xb.chunks_exact(c)) {
                for (((yv, &xv), &s), &t) in yr.iter_mut().zip(xr).zip(&scale).zip(&shift) {
                    let v = xv * s + t;
                    *yv = if relu && v < T::ZERO { T::ZERO } else { v };
                }
            }
        },
    );
    y
}

/// Normalisation constants shared by the backward kernels.
pub(crate) struct Normalization<'a> {
    pub(crate) mean: &'a [f64],
    pub(crate) inv_std: &'a [f64],
    pub(crate) relu: bool,
}

/// `[Σ g, Σ g · x̂]` per channel (`2 × C`), with `g = dy · [y > 0]` (no mask without ReLU)
/// and `x̂ = (x − mean) · inv_std`.
pub(crate) fn grad_sums<T: Scalar>(
    x: &[T],
    y: &[T],
    dy: &[T],
    c: usize,
    norm: &Normalization<'_>,
) -> Vec<f64> {
    reduce_rows(x, c, 2, |row, acc| {
        let r = row * c..(row + 1) * c;
        let (sum_g, sum_gx) = acc.split_at_mut(c);
        for (ch, ((&xv, &yv), &g)) in x[r.clone()].iter().zip(&y[r.clone()]).zip(&dy[r]).enumerate()
        {
            if norm.relu && yv <= T::ZERO {
                continue;
            }
            let g = g.to_f64();
            sum_g[ch] += g;
            sum_gx[ch] += g * (xv.to_f64() - norm.mean[ch]) * norm.inv_std[ch];
        }
    })
}

/// `dx = γ · inv_std · (g − mean_g − x̂ · mean_gx̂)` for batch statistics, or
/// `dx = γ · inv_std · g` when the statistics are constants (`sums = None`).
pub(crate) fn grad_input<T: Scalar>(
    x: &[T],
    y: &[T],
    dy: &[T],
    c: usize,
    norm: &Normalization<'_>,
    gamma: &[f64],
    sums: Option<&[f64]>,
) -> Vec<T> {
    let n = x.len().checked_div(c).unwrap_or(0);
    let inv_n = 1.0 / n.max(1) as f64;
    let k: Vec<f64> = gamma.iter().zip(norm.inv_std).map(|(g, s)| g * s).collect();
    let (mean_g, mean_gx) = match sums {
        Some(s) => (
            s[..c].iter().map(|v| v * inv_n).collect::<Vec<_>>(),
            s[c..].iter().map(|v| v * inv_n).collect::<Vec<_>>(),
        ),
        None => (vec![0.0; c], vec![0.0; c]),
    };
    let mut dx = vec![T::ZERO; x.len()];
    if c == 0 {
        return dx;
    }
    let chunk = ROWS_PER_BLOCK * c;
    dx.par_chunks_mut(chunk).enumerate().for_each(|(b, dxb)| {
        let base = b * chunk;
        for (r, dxr) in dxb.chunks_exact_mut(c).enumerate() {
            let row = base + r * c..base + (r + 1) * c;
            let (xr, yr, dyr) = (&x[row.clone()], &y[row.clone()], &dy[row]);
            for (ch, d) in dxr.iter_mut().enumerate() {
                let g = if norm.relu && yr[ch] <= T::ZERO { 0.0 } else { dyr[ch].to_f64() };
                let xhat = (xr[ch].to_f64() - norm.mean[ch]) * norm.inv_std[ch];
                *d = T::from_f64(k[ch] * (g - mean_g[ch] - xhat * mean_gx[ch]));
            }
        }
    });
    dx
}
