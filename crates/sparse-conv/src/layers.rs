//! Layers in candle-nn style: `new` from tensors, a constructor taking a `VarBuilder` that
//! fixes the parameter names, and `forward` on a [`SparseTensor`].

use std::sync::Arc;

use candle_core::{DType, Tensor, Var};
use candle_nn::{Init, VarBuilder};

use crate::batch_norm::{StatsSource, batch_norm_relu, batch_stats};
use crate::conv::{ConvDirection, sparse_conv};
use crate::coords::CoordSet;
use crate::error::{Error, Result};
use crate::kernel_map::{KernelMap, MapKey};
use crate::tensor::SparseTensor;

/// A layer that maps a sparse tensor to a sparse tensor (the sparse analogue of
/// `candle_nn::Module`).
pub trait SparseModule {
    /// Applies the layer.
    ///
    /// # Errors
    /// Layer-specific; see the implementor.
    fn forward(&self, x: &SparseTensor) -> Result<SparseTensor>;
}

/// Geometry of a sparse convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SparseConvConfig {
    /// Kernel edge length (1, 2, 3, 5, …).
    pub kernel_size: usize,
    /// Convolution stride: 1 keeps the coordinates, `s > 1` multiplies the tensor stride by
    /// `s` (or divides it, transposed).
    pub stride: u32,
    /// Whether this is the transposed (decoder) convolution.
    pub transposed: bool,
}

impl SparseConvConfig {
    /// Submanifold convolution: stride 1, output on the input's voxels.
    pub fn submanifold(kernel_size: usize) -> Self {
        Self { kernel_size, stride: 1, transposed: false }
    }

    /// Strided (downsampling) convolution onto `floor(c / (stride·ts))·(stride·ts)`.
    pub fn strided(kernel_size: usize, stride: u32) -> Self {
        Self { kernel_size, stride, transposed: false }
    }

    /// Transposed convolution back onto the finer set of tensor stride `ts / stride`
    /// (stride 1: the submanifold map with flipped offsets, SPEC §1.4).
    pub fn transposed(kernel_size: usize, stride: u32) -> Self {
        Self { kernel_size, stride, transposed: true }
    }
}

/// What a convolution on a given input will do: the (cached) kernel map, the direction to run
/// it in, and the output voxels and stride.
#[derive(Debug, Clone)]
pub struct ConvPlan {
    /// The kernel map, shared through the input's cache.
    pub map: Arc<KernelMap>,
    /// Forward for submanifold / strided, transposed for decoder convolutions.
    pub direction: ConvDirection,
    /// The output voxels.
    pub out_coords: Arc<CoordSet>,
    /// The output tensor stride.
    pub out_stride: u32,
}

/// Finds or builds the kernel map of a convolution with `config` on `x` and registers new
/// output coordinates in `x`'s cache.
///
/// # Errors
/// [`Error::Unsupported`] for kernel size 0, stride 0 or a stride that does not divide the
/// tensor stride of a transposed input; [`Error::MissingCoordinates`] if a transposed
/// convolution has no finer set to map onto.
pub fn plan_conv(x: &SparseTensor, config: SparseConvConfig) -> Result<ConvPlan> {
    let SparseConvConfig { kernel_size, stride, transposed } = config;
    let unsupported = |detail: String| Error::Unsupported { op: "plan_conv", detail };
    if kernel_size == 0 || stride == 0 {
        return Err(unsupported(format!("kernel size {kernel_size}, stride {stride}")));
    }
    let ts = x.tensor_stride();
    let cache = x.cache();
    if stride == 1 {
        let key =
            MapKey { input_id: x.coords().id(), kernel_size, tensor_stride: ts, conv_stride: 1 };
        let map = cache
            .get_or_build(key, || KernelMap::build(x.coords(), x.coords(), kernel_size, ts))?;
        let direction = if transposed { ConvDirection::Transposed } else { ConvDirection::Forward };
        return Ok(ConvPlan { map, direction, out_coords: Arc::clone(x.coords()), out_stride: ts });
    }
    if !transposed {
        let cell =
            ts.checked_mul(stride).ok_or_else(|| unsupported(format!("stride {ts}·{stride}")))?;
        let is_registered = cache.coords_at(ts).is_some_and(|c| c.id() == x.coords().id());
        let coarse = match cache.coords_at(cell) {
            Some(c) if is_registered => c,
            _ => {
                let c = x.coords().downsample(cell)?;
                if is_registered { cache.register_coords(cell, c) } else { c }
            }
        };
        let key = MapKey {
            input_id: x.coords().id(),
            kernel_size,
            tensor_stride: ts,
            conv_stride: stride,
        };
        let map =
            cache.get_or_build(key, || KernelMap::build(x.coords(), &coarse, kernel_size, ts))?;
        return Ok(ConvPlan {
            map,
            direction: ConvDirection::Forward,
            out_coords: coarse,
            out_stride: cell,
        });
    }
    if !ts.is_multiple_of(stride) {
        return Err(unsupported(format!(
            "transposed stride {stride} does not divide tensor stride {ts}"
        )));
    }
    let fine_ts = ts / stride;
    let fine = cache
        .coords_at(fine_ts)
        .ok_or(Error::MissingCoordinates { op: "plan_conv", tensor_stride: fine_ts })?;
    if cache.coords_at(ts).is_none_or(|c| c.id() != x.coords().id()) {
        return Err(Error::ShapeMismatch {
            op: "plan_conv",
            detail: format!("the input is not the cached coordinate set of stride {ts}"),
        });
    }
    let key =
        MapKey { input_id: fine.id(), kernel_size, tensor_stride: fine_ts, conv_stride: stride };
    let map =
        cache.get_or_build(key, || KernelMap::build(&fine, x.coords(), kernel_size, fine_ts))?;
    Ok(ConvPlan {
        map,
        direction: ConvDirection::Transposed,
        out_coords: fine,
        out_stride: fine_ts,
    })
}

/// A sparse 3-D convolution without bias (MS-SVConv uses none, SPEC §1.3).
#[derive(Debug, Clone)]
pub struct SparseConv3d {
    weight: Tensor,
    config: SparseConvConfig,
}

impl SparseConv3d {
    /// A convolution with weight `(kernel_size³, c_in, c_out)` (torchsparse's layout).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if the weight is not 3-D with `kernel_size³` offsets.
    pub fn new(weight: Tensor, config: SparseConvConfig) -> Result<Self> {
        let dims = weight.dims();
        if dims.len() != 3 || dims[0] != config.kernel_size.pow(3) {
            return Err(Error::ShapeMismatch {
                op: "SparseConv3d::new",
                detail: format!("weight {dims:?} for kernel size {}", config.kernel_size),
            });
        }
        Ok(Self { weight, config })
    }

    /// The weight `(kernel_size³, c_in, c_out)`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The geometry.
    pub fn config(&self) -> SparseConvConfig {
        self.config
    }
}

impl SparseModule for SparseConv3d {
    /// # Errors
    /// Those of [`plan_conv`] and [`sparse_conv`] (channel mismatch, dtype).
    fn forward(&self, x: &SparseTensor) -> Result<SparseTensor> {
        let plan = plan_conv(x, self.config)?;
        let out = sparse_conv(x.features(), &self.weight, &plan.map, plan.direction)?;
        SparseTensor::from_sorted(plan.out_coords, out, plan.out_stride, Arc::clone(x.cache()))
    }
}

/// A [`SparseConv3d`] whose weight is `vb`'s `"kernel"` (torchsparse's parameter name),
/// initialised like TP3D: Kaiming normal, fan-out, ReLU gain, where PyTorch's fan-out of the
/// torchsparse shape is `k³·c_out` for `k > 1` and `c_in` for `k = 1` (SPEC §1.3).
///
/// # Errors
/// [`Error::Candle`] if `vb` holds a `"kernel"` of another shape.
pub fn sparse_conv3d(
    c_in: usize,
    c_out: usize,
    config: SparseConvConfig,
    vb: VarBuilder<'_>,
) -> Result<SparseConv3d> {
    let k3 = config.kernel_size.pow(3);
    let fan_out = if config.kernel_size == 1 { c_in } else { k3 * c_out };
    let stdev = (2.0 / fan_out.max(1) as f64).sqrt();
    let weight =
        vb.get_with_hints((k3, c_in, c_out), "kernel", Init::Randn { mean: 0.0, stdev })?;
    SparseConv3d::new(weight, config)
}

/// Hyper-parameters of a sparse BatchNorm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchNormConfig {
    /// Weight of the new batch statistic in the running averages.
    pub momentum: f64,
    /// Added to the variance before the square root.
    pub eps: f64,
    /// Whether a ReLU follows (fused into the same pass).
    pub relu: bool,
}

impl BatchNormConfig {
    /// PyTorch's defaults (momentum 0.1, eps 1e-5), which every MS-SVConv BatchNorm uses
    /// (SPEC §1.3).
    pub fn pytorch(relu: bool) -> Self {
        Self { momentum: 0.1, eps: 1e-5, relu }
    }
}

/// BatchNorm(+ReLU) over the voxels of a sparse tensor, with PyTorch's running statistics.
#[derive(Debug, Clone)]
pub struct SparseBatchNorm {
    weight: Tensor,
    bias: Tensor,
    running_mean: Var,
    running_var: Var,
    config: BatchNormConfig,
}

impl SparseBatchNorm {
    /// A BatchNorm from its affine parameters and running statistics (all of length `C`).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if the four vectors differ in length.
    pub fn new(
        weight: Tensor,
        bias: Tensor,
        running_mean: Tensor,
        running_var: Tensor,
        config: BatchNormConfig,
    ) -> Result<Self> {
        let c = weight.dims1()?;
        if bias.dims1()? != c || running_mean.dims1()? != c || running_var.dims1()? != c {
            return Err(Error::ShapeMismatch {
                op: "SparseBatchNorm::new",
                detail: format!("{c} weights but bias / running stats of other lengths"),
            });
        }
        Ok(Self {
            weight,
            bias,
            running_mean: Var::from_tensor(&running_mean)?,
            running_var: Var::from_tensor(&running_var)?,
            config,
        })
    }

    /// Normalises `x`'s features: with batch statistics and a running-average update when
    /// `train`, with the running statistics otherwise.
    ///
    /// # Errors
    /// Those of [`Self::forward_features_t`].
    pub fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<SparseTensor> {
        x.with_features(self.forward_features_t(x.features(), train)?)
    }

    /// Normalises the rows of a dense `N × C` matrix (the same BatchNorm1d for per-point
    /// features that are not on a voxel grid).
    ///
    /// # Errors
    /// [`Error::Unsupported`] in training with fewer than 2 rows (the unbiased variance is
    /// undefined; PyTorch refuses too); [`Error::ShapeMismatch`] on a channel mismatch.
    pub fn forward_features_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let BatchNormConfig { momentum, eps, relu } = self.config;
        if !train {
            let mean = self.running_mean.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?;
            let var = self.running_var.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?;
            return batch_norm_relu(
                x,
                &self.weight,
                &self.bias,
                (&mean, &var),
                eps,
                relu,
                StatsSource::Fixed,
            );
        }
        let (n, _) = x.dims2()?;
        if n < 2 {
            return Err(Error::Unsupported {
                op: "SparseBatchNorm::forward_features_t",
                detail: format!("training statistics need at least 2 rows, got {n}"),
            });
        }
        let (mean, var) = batch_stats(x)?;
        let y = batch_norm_relu(
            x,
            &self.weight,
            &self.bias,
            (&mean, &var),
            eps,
            relu,
            StatsSource::Batch,
        )?;
        let unbias = n as f64 / (n - 1) as f64;
        let update = |running: &Var, batch: Vec<f64>| -> Result<()> {
            let old = running.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?;
            let new: Vec<f64> =
                old.iter().zip(batch).map(|(o, b)| (1.0 - momentum) * o + momentum * b).collect();
            let t =
                Tensor::from_vec(new, old.len(), running.device())?.to_dtype(running.dtype())?;
            running.set(&t)?;
            Ok(())
        };
        update(&self.running_mean, mean)?;
        update(&self.running_var, var.iter().map(|v| v * unbias).collect())?;
        Ok(y)
    }

    /// The running mean.
    pub fn running_mean(&self) -> &Tensor {
        self.running_mean.as_tensor()
    }

    /// The running (unbiased) variance.
    pub fn running_var(&self) -> &Tensor {
        self.running_var.as_tensor()
    }

    /// The hyper-parameters.
    pub fn config(&self) -> BatchNormConfig {
        self.config
    }
}

/// A [`SparseBatchNorm`] with PyTorch `BatchNorm1d` parameter names: `weight` (γ, init 1),
/// `bias` (β, init 0), `running_mean` (0) and `running_var` (1).
///
/// # Errors
/// [`Error::Candle`] if `vb` holds these names with other shapes.
pub fn sparse_batch_norm(
    channels: usize,
    config: BatchNormConfig,
    vb: VarBuilder<'_>,
) -> Result<SparseBatchNorm> {
    let weight = vb.get_with_hints(channels, "weight", Init::Const(1.0))?;
    let bias = vb.get_with_hints(channels, "bias", Init::Const(0.0))?;
    let running_mean = vb.get_with_hints(channels, "running_mean", Init::Const(0.0))?;
    let running_var = vb.get_with_hints(channels, "running_var", Init::Const(1.0))?;
    SparseBatchNorm::new(weight, bias, running_mean, running_var, config)
}
