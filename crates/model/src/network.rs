//! MS-SVConv (SPEC §1.1–1.2): one sparse U-Net run on the cloud voxelised at S grids (shared
//! or independent weights), each head's voxel features gathered back to the points and
//! reduced by the post-MLP, L2-normalised, concatenated, fused by a two-block MLP and
//! L2-normalised again.

use candle_core::{Device, Tensor};
use candle_nn::{Init, Linear, Module as _, VarBuilder};
use msreg_sparse_conv::{BatchNormConfig, SparseBatchNorm, sparse_batch_norm};
use nalgebra::Point3;

use rayon::prelude::*;

use crate::config::{FpfhInput, ModelConfig};
use crate::error::{Error, Result};
use crate::fpfh_input::{FPFH_INPUT_DIM, fpfh_input_rows, fpfh_input_rows_at};
use crate::unet::SparseUnet;
use crate::voxelize::voxelize_batch;

/// Slope of every LeakyReLU in the MLPs (SPEC §1.1, §1.2).
const LEAKY_SLOPE: f64 = 0.2;
/// Added to norms before dividing, as the reference does.
const NORM_EPS: f64 = 1e-20;
/// Rows per block of [`MsSvConv::forward_at`]'s fusion: 512 rows of the widest tensor it
/// makes (three grids' 33 columns) stay under the 64 Ki elements from which candle 0.10 and
/// 0.11 parallelise an element-wise operation on their own pool (0.9, the workspace's, runs
/// it on the calling thread); the blocks run in parallel on our threads with either.
const FUSE_BLOCK_ROWS: usize = 512;

/// `LeakyReLU(BN(Linear(x)))` over rows (TP3D's `MLP` block).
#[derive(Debug, Clone)]
struct MlpBlock {
    linear: Linear,
    bn: SparseBatchNorm,
}

impl MlpBlock {
    /// PyTorch's default `Linear` init (uniform ±1/√fan_in for weight and bias).
    fn new(
        c_in: usize,
        c_out: usize,
        bias: bool,
        bn_momentum: f64,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        let bound = 1.0 / (c_in.max(1) as f64).sqrt();
        let init = Init::Uniform { lo: -bound, up: bound };
        let lin = vb.pp("linear");
        let weight = lin.get_with_hints((c_out, c_in), "weight", init)?;
        let bias = bias.then(|| lin.get_with_hints(c_out, "bias", init)).transpose()?;
        let bn_config = BatchNormConfig { momentum: bn_momentum, eps: 1e-5, relu: false };
        Ok(Self {
            linear: Linear::new(weight, bias),
            bn: sparse_batch_norm(c_out, bn_config, vb.pp("bn"))?,
        })
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = self.bn.forward_features_t(&self.linear.forward(x)?, train)?;
        Ok(candle_nn::ops::leaky_relu(&y, LEAKY_SLOPE)?)
    }
}

/// One head's weights: the U-Net and the per-point post-MLP (64·width → descriptor).
#[derive(Debug, Clone)]
struct Head {
    unet: SparseUnet,
    post_mlp: MlpBlock,
}

/// The learned correction of the FPFH skip ([`crate::config::FpfhInput::skip`]): `delta`
/// (`descriptor_dim ×` the input's columns) and the gate of the learned branch, both zero at
/// initialisation.
#[derive(Debug, Clone)]
struct FpfhSkip {
    delta: Tensor,
    gate: Tensor,
    gate_bound: Option<f64>,
}

impl FpfhSkip {
    fn new(
        dim: usize,
        columns: usize,
        gate_bound: Option<f64>,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        let zero = Init::Const(0.0);
        Ok(Self {
            delta: vb.get_with_hints((dim, columns), "delta", zero)?,
            gate: vb.get_with_hints(1, "gate", zero)?,
            gate_bound,
        })
    }

    /// The learned branch's weight: the gate, or `b · tanh(g / b)` under a bound `b` (the
    /// same value and slope at zero, so a bound does not change how training starts).
    fn weight(&self) -> Result<Tensor> {
        Ok(match self.gate_bound {
            Some(b) => ((&self.gate / b)?.tanh()? * b)?,
            None => self.gate.clone(),
        })
    }

    /// `normalize(S(h) + h·Δᵀ + g · learned)` for histogram rows `h` (the finest grid's
    /// first) and unit rows `learned`.
    fn forward(&self, histograms: &Tensor, learned: &Tensor) -> Result<Tensor> {
        let dim = learned.dim(1)?;
        let kept = dim.min(FPFH_INPUT_DIM);
        let mut skip = histograms.narrow(1, 0, kept)?;
        if kept < dim {
            skip = skip.pad_with_zeros(1, 0, dim - kept)?;
        }
        let corrected = (skip + histograms.matmul(&self.delta.t()?)?)?;
        l2_normalize(&(corrected + learned.broadcast_mul(&self.weight()?)?)?)
    }
}

/// The MS-SVConv descriptor network.
///
/// Parameter names (what a weight file holds): `heads.{h}.unet.…`, `heads.{h}.post_mlp.…`
/// (one head `h = 0` with shared weights, one per grid otherwise) and `fusion.{0,1}.…`.
/// With [`ModelConfig::fpfh_input`] the first fusion block also reads each point's FPFH
/// input, its weight's last [`ModelConfig::fpfh_columns`] columns; with its `skip`,
/// `fpfh_skip.delta` and `fpfh_skip.gate` carry the histogram to the output; with its
/// `histogram_only` there are no heads and the fusion reads the input alone.
#[derive(Debug, Clone)]
pub struct MsSvConv {
    config: ModelConfig,
    heads: Vec<Head>,
    fusion: [MlpBlock; 2],
    fpfh_skip: Option<FpfhSkip>,
    device: Device,
}

impl MsSvConv {
    /// Builds the network of `config`, creating or loading its parameters through `vb`.
    ///
    /// # Errors
    /// [`crate::Error::Config`] for an invalid configuration; a candle error if `vb` holds a
    /// parameter of another shape (e.g. weights of another width).
    pub fn new(config: &ModelConfig, vb: VarBuilder<'_>) -> Result<Self> {
        config.validate()?;
        let channels = config.channels();
        let n_weight_sets = match (config.has_unet(), config.shared_weights) {
            (false, _) => 0,
            (true, true) => 1,
            (true, false) => config.num_heads(),
        };
        let dim = config.descriptor_dim;
        let heads = (0..n_weight_sets)
            .map(|h| {
                let vh = vb.pp("heads").pp(h.to_string());
                Ok(Head {
                    unet: SparseUnet::new(channels, vh.pp("unet"))?,
                    post_mlp: MlpBlock::new(channels.decoder, dim, true, 0.1, vh.pp("post_mlp"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let vf = vb.pp("fusion");
        let fusion = [
            MlpBlock::new(Self::fusion_inputs(config), dim, false, 0.05, vf.pp("0"))?,
            MlpBlock::new(dim, dim, false, 0.05, vf.pp("1"))?,
        ];
        let fpfh_skip = match &config.fpfh_input {
            Some(input) if input.skip => Some(FpfhSkip::new(
                dim,
                config.fpfh_columns(),
                input.gate_bound,
                vb.pp("fpfh_skip"),
            )?),
            _ => None,
        };
        Ok(Self { config: config.clone(), heads, fusion, fpfh_skip, device: vb.device().clone() })
    }

    /// Columns the first fusion block reads: every head's descriptor (none without a U-Net),
    /// then the FPFH input.
    pub fn fusion_inputs(config: &ModelConfig) -> usize {
        let heads = if config.has_unet() { config.num_heads() } else { 0 };
        heads * config.descriptor_dim + config.fpfh_columns()
    }

    /// The same weights on grids rescaled so that the finest is `finest_m` (see
    /// [`ModelConfig::with_finest_grid`]); the tensors are shared, not copied.
    ///
    /// # Errors
    /// [`crate::Error::Config`] if `finest_m` is not a positive length.
    pub fn with_finest_grid(&self, finest_m: f64) -> Result<Self> {
        Ok(Self { config: self.config.with_finest_grid(finest_m)?, ..self.clone() })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The device the parameters live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Descriptors of every point of every cloud: a `(Σ Nᵢ) × descriptor_dim` f32 tensor,
    /// rows in cloud order then point order, each row of unit length.
    ///
    /// All clouds are one batch: in training (`train`) the BatchNorm statistics are over the
    /// whole batch, as the reference computes them for the sources (then the targets) of a
    /// mini-batch (SPEC §1.1).
    ///
    /// # Errors
    /// [`crate::Error::Input`] for an empty cloud or a non-finite point; engine errors (in
    /// training, a level with fewer than 2 voxels).
    pub fn forward_t(&self, clouds: &[&[Point3<f32>]], train: bool) -> Result<Tensor> {
        let unet_grids =
            if self.config.has_unet() { &self.config.grid_sizes_m[..] } else { &[][..] };
        let mut per_head = unet_grids
            .iter()
            .enumerate()
            .map(|(s, &grid_m)| {
                let head = &self.heads[if self.config.shared_weights { 0 } else { s }];
                let batch = voxelize_batch(clouds, grid_m, &self.device)?;
                let voxels = head.unet.forward_t(&batch.tensor, train)?;
                let points = voxels.features().index_select(&batch.point_rows, 0)?;
                l2_normalize(&head.post_mlp.forward_t(&points, train)?)
            })
            .collect::<Result<Vec<_>>>()?;
        let histograms = match &self.config.fpfh_input {
            Some(input) => {
                let per_grid = self
                    .fpfh_grids(input)
                    .iter()
                    .map(|&grid_m| self.fpfh_tensor(clouds, grid_m, input))
                    .collect::<Result<Vec<_>>>()?;
                let histograms = Tensor::cat(&per_grid, 1)?;
                per_head.push(histograms.clone());
                Some(histograms)
            }
            None => None,
        };
        self.fuse(&per_head, histograms.as_ref(), train)
    }

    /// Descriptors of the points `at` of `cloud` (indices; row `k` for point `at[k]`) for a
    /// model without a U-Net, whose descriptor of a point reads that point's FPFH input
    /// only: each row is that point's row of [`MsSvConv::forward_t`] in evaluation mode, up
    /// to the rounding of a matrix product over fewer rows.
    ///
    /// # Errors
    /// [`crate::Error::Config`] for a model with a U-Net (its descriptors depend on the
    /// whole voxel grid); as [`MsSvConv::forward_t`], and [`crate::Error::Input`] for an
    /// index past the cloud.
    pub fn forward_at(&self, cloud: &[Point3<f32>], at: &[u32]) -> Result<Tensor> {
        let Some(input) = self.config.fpfh_input.as_ref().filter(|_| !self.config.has_unet())
        else {
            return Err(Error::Config(
                "only a model without a U-Net describes a subset of a cloud's points".into(),
            ));
        };
        // The grids in parallel: each has sequential parts (its KD-tree, the orientation's
        // spanning tree) that the others' work overlaps.
        let per_grid = self
            .fpfh_grids(input)
            .par_iter()
            .map(|&grid_m| fpfh_input_rows_at(cloud, at, grid_m, input))
            .collect::<Result<Vec<_>>>()?;
        // The fusion in blocks of rows, in parallel: a block is small enough that candle runs
        // each of its element-wise operations on the calling thread. Over the whole subset
        // it hands them to its own pool, and that hand-off, while the pipeline's threads
        // describe the other cloud, costs several times the arithmetic of this small network.
        // An empty subset is one empty block: a (0 × descriptor) answer, not an error.
        let starts: Vec<usize> = (0..at.len().max(1)).step_by(FUSE_BLOCK_ROWS).collect();
        let width = per_grid.len() * FPFH_INPUT_DIM;
        let blocks = starts
            .into_par_iter()
            .map(|start| {
                let rows = start..at.len().min(start + FUSE_BLOCK_ROWS);
                let values: Vec<f32> = rows
                    .clone()
                    .flat_map(|r| {
                        per_grid
                            .iter()
                            .flat_map(move |g| &g[r * FPFH_INPUT_DIM..(r + 1) * FPFH_INPUT_DIM])
                    })
                    .copied()
                    .collect();
                let histograms = Tensor::from_vec(values, (rows.len(), width), &self.device)?;
                self.fuse(std::slice::from_ref(&histograms), Some(&histograms), false)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Tensor::cat(&blocks, 0)?)
    }

    /// The grids an FPFH input is computed at: each model grid with `per_grid`, else the
    /// finest only.
    fn fpfh_grids(&self, input: &FpfhInput) -> &[f64] {
        let grids = if input.per_grid { self.config.num_heads() } else { 1 };
        &self.config.grid_sizes_m[..grids]
    }

    /// The fusion MLP over the heads' descriptors and the FPFH input (`per_head`, side by
    /// side), normalised, then the FPFH skip when the model has one.
    fn fuse(
        &self,
        per_head: &[Tensor],
        histograms: Option<&Tensor>,
        train: bool,
    ) -> Result<Tensor> {
        let x = Tensor::cat(per_head, 1)?;
        let x = self.fusion[1].forward_t(&self.fusion[0].forward_t(&x, train)?, train)?;
        let learned = l2_normalize(&x)?;
        match (&self.fpfh_skip, histograms) {
            (Some(skip), Some(h)) => skip.forward(h, &learned),
            _ => Ok(learned),
        }
    }

    /// Every cloud's FPFH input at `grid_m`: a `(Σ Nᵢ) × FPFH_INPUT_DIM` tensor.
    fn fpfh_tensor(
        &self,
        clouds: &[&[Point3<f32>]],
        grid_m: f64,
        input: &FpfhInput,
    ) -> Result<Tensor> {
        let rows = clouds
            .par_iter()
            .map(|c| fpfh_input_rows(c, grid_m, input))
            .collect::<Result<Vec<_>>>()?
            .concat();
        let n = rows.len() / FPFH_INPUT_DIM;
        Ok(Tensor::from_vec(rows, (n, FPFH_INPUT_DIM), &self.device)?)
    }
}

/// Divides each row by its Euclidean norm (+1e-20, SPEC §1.1).
///
/// # Errors
/// A candle error for a non-2-D tensor.
pub fn l2_normalize(x: &Tensor) -> Result<Tensor> {
    let norm = (x.sqr()?.sum_keepdim(1)?.sqrt()? + NORM_EPS)?;
    Ok(x.broadcast_div(&norm)?)
}
