//! Fused BatchNorm (+ optional ReLU) over the active voxels, as a candle `CustomOp3`.
//!
//! The rows of the `N × C` feature matrix are the batch (PyTorch `BatchNorm1d` over the
//! voxel features, SPEC §1.3). In training the statistics are the biased batch mean and
//! variance and the backward pass includes their dependence on the input; in evaluation they
//! are the running statistics and are constants.

use std::sync::Arc;

use candle_core::backend::BackendStorage as _;
use candle_core::{CpuStorage, CustomOp1, CustomOp3, DType, Layout, Shape, Tensor, bail};

use crate::batch_norm_cpu::{Affine, Normalization, grad_input, grad_sums, mean_var, normalize};
use crate::error::{Error, Result};

/// Where the normalisation statistics come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatsSource {
    /// The current batch (training mode); gradients flow through the statistics.
    Batch,
    /// Given constants, e.g. running statistics (evaluation mode).
    Fixed,
}

/// Per-channel mean and biased variance of the rows of an `N × C` f32/f64 matrix.
///
/// # Errors
/// [`Error::Candle`] for a non-2-D, non-float or non-CPU tensor.
pub fn batch_stats(x: &Tensor) -> Result<(Vec<f64>, Vec<f64>)> {
    let (_, c) = x.dims2()?;
    let stats = x.contiguous()?.apply_op1_no_bwd(&BatchStatsOp)?;
    let v = stats.flatten_all()?.to_vec1::<f64>()?;
    Ok((v[..c].to_vec(), v[c..].to_vec()))
}

/// `y = relu?((x − mean) / sqrt(var + eps) · gamma + beta)` over the rows of `x (N × C)`,
/// with autograd for `x`, `gamma` and `beta`.
///
/// `mean` and `var` (biased) are the statistics to normalise with; with
/// [`StatsSource::Batch`] they must be `x`'s own [`batch_stats`] and the gradient of `x`
/// includes their dependence on `x`.
///
/// # Errors
/// [`Error::ShapeMismatch`] if a per-channel vector does not have `C` entries;
/// [`Error::Candle`] for unsupported dtypes or devices.
pub fn batch_norm_relu(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    (mean, var): (&[f64], &[f64]),
    eps: f64,
    relu: bool,
    source: StatsSource,
) -> Result<Tensor> {
    let (_, c) = x.dims2()?;
    if gamma.dims1()? != c || beta.dims1()? != c || mean.len() != c || var.len() != c {
        return Err(Error::ShapeMismatch {
            op: "batch_norm_relu",
            detail: format!(
                "{c} channels, gamma {:?}, beta {:?}, {} means, {} variances",
                gamma.dims(),
                beta.dims(),
                mean.len(),
                var.len()
            ),
        });
    }
    let inv_std: Vec<f64> = var.iter().map(|v| 1.0 / (v + eps).sqrt()).collect();
    let op = BatchNormReluOp { mean: mean.into(), inv_std: inv_std.into(), relu, source };
    Ok(x.contiguous()?.apply_op3(&gamma.contiguous()?, &beta.contiguous()?, op)?)
}

/// Reference of [`batch_norm_relu`] with batch statistics, composed from candle ops.
///
/// # Errors
/// [`Error::Candle`] for inconsistent shapes.
pub fn batch_norm_relu_slow(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    eps: f64,
    relu: bool,
) -> Result<Tensor> {
    let mean = x.mean_keepdim(0)?;
    let centred = x.broadcast_sub(&mean)?;
    let var = centred.sqr()?.mean_keepdim(0)?;
    let y =
        centred.broadcast_div(&(var + eps)?.sqrt()?)?.broadcast_mul(gamma)?.broadcast_add(beta)?;
    Ok(if relu { y.relu()? } else { y })
}

fn slice<'a, T>(data: &'a [T], layout: &Layout, op: &str) -> candle_core::Result<&'a [T]> {
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => bail!("{op}: arguments must be contiguous"),
    }
}

fn to_f64_vec(s: &CpuStorage, l: &Layout, op: &str) -> candle_core::Result<Vec<f64>> {
    Ok(match s {
        CpuStorage::F32(v) => slice(v, l, op)?.iter().map(|&x| f64::from(x)).collect(),
        CpuStorage::F64(v) => slice(v, l, op)?.to_vec(),
        other => bail!("{op}: dtype {:?} unsupported (f32 or f64)", other.dtype()),
    })
}

/// `x (N × C) → (2 × C)` f64: row 0 the mean, row 1 the biased variance.
struct BatchStatsOp;

impl CustomOp1 for BatchStatsOp {
    fn name(&self) -> &'static str {
        "msreg-batch-stats"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (_, c) = l.shape().dims2()?;
        let (mean, var) = match s {
            CpuStorage::F32(v) => mean_var(slice(v, l, self.name())?, c),
            CpuStorage::F64(v) => mean_var(slice(v, l, self.name())?, c),
            other => bail!("{}: dtype {:?} unsupported", self.name(), other.dtype()),
        };
        Ok((CpuStorage::F64([mean, var].concat()), Shape::from((2, c))))
    }
}

/// The forward op `(x, gamma, beta) → y`.
#[derive(Debug, Clone)]
struct BatchNormReluOp {
    mean: Arc<[f64]>,
    inv_std: Arc<[f64]>,
    relu: bool,
    source: StatsSource,
}

impl BatchNormReluOp {
    fn norm(&self) -> Normalization<'_> {
        Normalization { mean: &self.mean, inv_std: &self.inv_std, relu: self.relu }
    }
}

impl CustomOp3 for BatchNormReluOp {
    fn name(&self) -> &'static str {
        "msreg-batch-norm-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (_, c) = l1.shape().dims2()?;
        let gamma = to_f64_vec(s2, l2, self.name())?;
        let beta = to_f64_vec(s3, l3, self.name())?;
        if gamma.len() != c || beta.len() != c {
            bail!(
                "{}: {c} channels but {} / {} affine entries",
                self.name(),
                gamma.len(),
                beta.len()
            );
        }
        let scale: Vec<f64> = gamma.iter().zip(self.inv_std.iter()).map(|(g, s)| g * s).collect();
        let shift = beta.iter().zip(&scale).zip(self.mean.iter()).map(|((b, s), m)| b - m * s);
        let affine = Affine { shift: shift.collect(), scale };
        let out = match s1 {
            CpuStorage::F32(v) => {
                CpuStorage::F32(normalize(slice(v, l1, self.name())?, c, &affine, self.relu))
            }
            CpuStorage::F64(v) => {
                CpuStorage::F64(normalize(slice(v, l1, self.name())?, c, &affine, self.relu))
            }
            other => bail!("{}: dtype {:?} unsupported (f32 or f64)", self.name(), other.dtype()),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let sums_op = BatchNormGradSumsOp { fwd: self.clone() };
        let sums = x.apply_op3_no_bwd(res, &grad, &sums_op)?;
        let sums_vec = sums.flatten_all()?.to_vec1::<f64>()?;
        let input_op = BatchNormGradInputOp {
            fwd: self.clone(),
            gamma: gamma.to_dtype(DType::F64)?.to_vec1::<f64>()?.into(),
            sums: match self.source {
                StatsSource::Batch => Some(sums_vec.into()),
                StatsSource::Fixed => None,
            },
        };
        let dx = x.apply_op3_no_bwd(res, &grad, &input_op)?;
        let d_beta = sums.get(0)?.to_dtype(gamma.dtype())?;
        let d_gamma = sums.get(1)?.to_dtype(gamma.dtype())?;
        Ok((Some(dx), Some(d_gamma), Some(d_beta)))
    }
}

/// Runs `f` on the three same-dtype f32/f64 slices of `(x, y, dy)`.
macro_rules! with_xyd {
    ($op:expr, $s1:expr, $l1:expr, $s2:expr, $l2:expr, $s3:expr, $l3:expr, |$x:ident, $y:ident, $d:ident| $f32:expr, $f64:expr) => {
        match ($s1, $s2, $s3) {
            (CpuStorage::F32(a), CpuStorage::F32(b), CpuStorage::F32(g)) => {
                let ($x, $y, $d) = (slice(a, $l1, $op)?, slice(b, $l2, $op)?, slice(g, $l3, $op)?);
                $f32
            }
            (CpuStorage::F64(a), CpuStorage::F64(b), CpuStorage::F64(g)) => {
                let ($x, $y, $d) = (slice(a, $l1, $op)?, slice(b, $l2, $op)?, slice(g, $l3, $op)?);
                $f64
            }
            _ => bail!("{}: x, y and dy must all be f32 or all f64", $op),
        }
    };
}

/// `(x, y, dy) → (2 × C)` f64: `[Σ g, Σ g · x̂]`.
struct BatchNormGradSumsOp {
    fwd: BatchNormReluOp,
}

impl CustomOp3 for BatchNormGradSumsOp {
    fn name(&self) -> &'static str {
        "msreg-batch-norm-relu-grad-sums"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (_, c) = l1.shape().dims2()?;
        let norm = self.fwd.norm();
        let sums = with_xyd!(
            self.name(),
            s1,
            l1,
            s2,
            l2,
            s3,
            l3,
            |x, y, d| grad_sums(x, y, d, c, &norm),
            grad_sums(x, y, d, c, &norm)
        );
        Ok((CpuStorage::F64(sums), Shape::from((2, c))))
    }
}

/// `(x, y, dy) → dx`.
struct BatchNormGradInputOp {
    fwd: BatchNormReluOp,
    gamma: Arc<[f64]>,
    sums: Option<Arc<[f64]>>,
}

impl CustomOp3 for BatchNormGradInputOp {
    fn name(&self) -> &'static str {
        "msreg-batch-norm-relu-grad-input"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (_, c) = l1.shape().dims2()?;
        let norm = self.fwd.norm();
        let sums = self.sums.as_deref();
        let dx = with_xyd!(
            self.name(),
            s1,
            l1,
            s2,
            l2,
            s3,
            l3,
            |x, y, d| CpuStorage::F32(grad_input(x, y, d, c, &norm, &self.gamma, sums)),
            CpuStorage::F64(grad_input(x, y, d, c, &norm, &self.gamma, sums))
        );
        Ok((dx, l1.shape().clone()))
    }
}
