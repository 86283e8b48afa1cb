//! The fused sparse convolution as candle `CustomOp2`s with hand-written backward passes.
//!
//! One op covers every kind: a submanifold or strided convolution runs a [`KernelMap`] in
//! its forward direction, a transposed convolution runs the encoder's map backwards
//! (SPEC §1.4). The data gradient of either is the other direction with the weight read
//! transposed; the weight gradient is a per-offset `Xᵀ·dY` over the pairs.

use std::sync::Arc;

use candle_core::backend::BackendStorage as _;
use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor, bail};

use crate::conv_cpu::{ConvDims, WeightOrder, gather_gemm_scatter, weight_grad};
use crate::error::{Error, Result};
use crate::kernel_map::KernelMap;

/// Which way a kernel map is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ConvDirection {
    /// Input rows are the map's input set, output rows its output set:
    /// `out[o] = Σ_δ in[o + δ] · W[δ]`.
    Forward,
    /// The transposed convolution: input rows are the map's output set, output rows its
    /// input set: `out[i] = Σ_{(i, o, δ)} in[o] · W[δ]`.
    Transposed,
}

impl ConvDirection {
    fn is_transposed(self) -> bool {
        self == Self::Transposed
    }

    /// Rows of the tensor this direction reads from `map`.
    pub fn n_src(self, map: &KernelMap) -> usize {
        if self.is_transposed() { map.n_out() } else { map.n_in() }
    }

    /// Rows of the tensor this direction writes.
    pub fn n_dst(self, map: &KernelMap) -> usize {
        if self.is_transposed() { map.n_in() } else { map.n_out() }
    }

    fn reversed(self) -> Self {
        if self.is_transposed() { Self::Forward } else { Self::Transposed }
    }
}

/// Sparse convolution of `features (n_src × c_in)` with `weight (offsets × c_in × c_out)`
/// along `map`, with autograd support for both arguments (f32 or f64, CPU).
///
/// Result: `(n_dst × c_out)` in the row order of the destination coordinate set.
///
/// # Errors
/// [`Error::ShapeMismatch`] if the rows, channels or offset count disagree with `map`;
/// [`Error::Candle`] for an unsupported dtype, device or layout.
pub fn sparse_conv(
    features: &Tensor,
    weight: &Tensor,
    map: &Arc<KernelMap>,
    direction: ConvDirection,
) -> Result<Tensor> {
    let (n, c_in) = features.dims2()?;
    let (k, w_in, _c_out) = weight.dims3()?;
    if n != direction.n_src(map) || k != map.num_offsets() || w_in != c_in {
        return Err(Error::ShapeMismatch {
            op: "sparse_conv",
            detail: format!(
                "features {n}×{c_in}, weight {:?}; the map expects {} rows and {} offsets",
                weight.dims(),
                direction.n_src(map),
                map.num_offsets()
            ),
        });
    }
    let op = SparseConvOp { map: Arc::clone(map), direction };
    Ok(features.contiguous()?.apply_op2(&weight.contiguous()?, op)?)
}

/// The data gradient of [`sparse_conv`]: `grad_out (n_dst × c_out)` and the weight give
/// `grad_features (n_src × c_in)`. No autograd (this is what the backward pass runs).
///
/// # Errors
/// [`Error::Candle`] on shape, dtype or layout mismatches.
pub fn sparse_conv_data_grad(
    grad_out: &Tensor,
    weight: &Tensor,
    map: &Arc<KernelMap>,
    direction: ConvDirection,
) -> Result<Tensor> {
    let op = SparseConvDataGradOp { map: Arc::clone(map), direction };
    Ok(grad_out.contiguous()?.apply_op2_no_bwd(&weight.contiguous()?, &op)?)
}

/// The weight gradient of [`sparse_conv`]: `features (n_src × c_in)` and
/// `grad_out (n_dst × c_out)` give `(offsets × c_in × c_out)`. No autograd.
///
/// # Errors
/// [`Error::Candle`] on shape, dtype or layout mismatches.
pub fn sparse_conv_weight_grad(
    features: &Tensor,
    grad_out: &Tensor,
    map: &Arc<KernelMap>,
    direction: ConvDirection,
) -> Result<Tensor> {
    let op = SparseConvWeightGradOp { map: Arc::clone(map), direction };
    Ok(features.contiguous()?.apply_op2_no_bwd(&grad_out.contiguous()?, &op)?)
}

/// The forward op: `(features, weight) → out`. Its backward calls
/// [`SparseConvDataGradOp`] and [`SparseConvWeightGradOp`].
#[derive(Debug, Clone)]
pub struct SparseConvOp {
    map: Arc<KernelMap>,
    direction: ConvDirection,
}

impl SparseConvOp {
    /// The op for `map` applied in `direction`.
    pub fn new(map: Arc<KernelMap>, direction: ConvDirection) -> Self {
        Self { map, direction }
    }
}

/// Checks one contiguous 2-D/3-D argument and returns its slice of `storage`.
fn contiguous_slice<'a, T>(
    data: &'a [T],
    layout: &Layout,
    op: &str,
) -> candle_core::Result<&'a [T]> {
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => bail!("{op}: arguments must be contiguous"),
    }
}

/// Runs `f` on the f32 or f64 slices of two storages of the same dtype.
macro_rules! dispatch_float2 {
    ($op:expr, $s1:expr, $l1:expr, $s2:expr, $l2:expr, |$a:ident, $b:ident| $body:expr) => {
        match ($s1, $s2) {
            (CpuStorage::F32(a), CpuStorage::F32(b)) => {
                let $a = contiguous_slice(a, $l1, $op)?;
                let $b = contiguous_slice(b, $l2, $op)?;
                CpuStorage::F32($body)
            }
            (CpuStorage::F64(a), CpuStorage::F64(b)) => {
                let $a = contiguous_slice(a, $l1, $op)?;
                let $b = contiguous_slice(b, $l2, $op)?;
                CpuStorage::F64($body)
            }
            (a, b) => bail!(
                "{}: dtypes {:?}/{:?} unsupported (f32 or f64, both the same)",
                $op,
                a.dtype(),
                b.dtype()
            ),
        }
    };
}

impl CustomOp2 for SparseConvOp {
    fn name(&self) -> &'static str {
        "msreg-sparse-conv3d"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (n, c_in) = l1.shape().dims2()?;
        let (k, w_in, c_out) = l2.shape().dims3()?;
        let n_src = self.direction.n_src(&self.map);
        if n != n_src || k != self.map.num_offsets() || w_in != c_in {
            bail!(
                "{}: features {n}×{c_in}, weight {k}×{w_in}×{c_out}, map {n_src} rows",
                self.name()
            );
        }
        let n_dst = self.direction.n_dst(&self.map);
        let dims = ConvDims { c_src: c_in, c_dst: c_out, n_dst };
        let t = self.direction.is_transposed();
        let out = dispatch_float2!(self.name(), s1, l1, s2, l2, |x, w| {
            gather_gemm_scatter(&self.map, t, x, w, WeightOrder::SrcDst, dims)
        });
        Ok((out, Shape::from((n_dst, c_out))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        // Skip the gradients nobody asked for: the network input's features and frozen
        // weights are not tracked, and candle would only throw those gradients away.
        let dx = if x.track_op() {
            let op = SparseConvDataGradOp { map: Arc::clone(&self.map), direction: self.direction };
            Some(grad.apply_op2_no_bwd(w, &op)?)
        } else {
            None
        };
        let dw = if w.track_op() {
            let op =
                SparseConvWeightGradOp { map: Arc::clone(&self.map), direction: self.direction };
            Some(x.apply_op2_no_bwd(&grad, &op)?)
        } else {
            None
        };
        Ok((dx, dw))
    }
}

/// `(grad_out, weight) → grad_features` of a [`SparseConvOp`] with the same map and
/// direction: the reversed direction with each `W[δ]` transposed.
#[derive(Debug, Clone)]
pub struct SparseConvDataGradOp {
    map: Arc<KernelMap>,
    direction: ConvDirection,
}

impl CustomOp2 for SparseConvDataGradOp {
    fn name(&self) -> &'static str {
        "msreg-sparse-conv3d-grad-data"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (n, c_out) = l1.shape().dims2()?;
        let (k, c_in, w_out) = l2.shape().dims3()?;
        let back = self.direction.reversed();
        if n != back.n_src(&self.map) || k != self.map.num_offsets() || w_out != c_out {
            bail!("{}: grad {n}×{c_out}, weight {k}×{c_in}×{w_out}", self.name());
        }
        let n_dst = back.n_dst(&self.map);
        let dims = ConvDims { c_src: c_out, c_dst: c_in, n_dst };
        let t = back.is_transposed();
        // The forward weight `(offsets, c_in, c_out)` read as `(offsets, c_dst, c_src)`.
        let out = dispatch_float2!(self.name(), s1, l1, s2, l2, |dy, w| {
            gather_gemm_scatter(&self.map, t, dy, w, WeightOrder::DstSrc, dims)
        });
        Ok((out, Shape::from((n_dst, c_in))))
    }
}

/// `(features, grad_out) → grad_weight (offsets × c_in × c_out)` of a [`SparseConvOp`].
#[derive(Debug, Clone)]
pub struct SparseConvWeightGradOp {
    map: Arc<KernelMap>,
    direction: ConvDirection,
}

impl CustomOp2 for SparseConvWeightGradOp {
    fn name(&self) -> &'static str {
        "msreg-sparse-conv3d-grad-weight"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (n_x, c_in) = l1.shape().dims2()?;
        let (n_dy, c_out) = l2.shape().dims2()?;
        if n_x != self.direction.n_src(&self.map) || n_dy != self.direction.n_dst(&self.map) {
            bail!("{}: features {n_x}×{c_in}, grad {n_dy}×{c_out}", self.name());
        }
        let t = self.direction.is_transposed();
        let out = dispatch_float2!(self.name(), s1, l1, s2, l2, |x, dy| {
            weight_grad(&self.map, t, x, c_in, dy, c_out)
        });
        Ok((out, Shape::from((self.map.num_offsets(), c_in, c_out))))
    }
}
