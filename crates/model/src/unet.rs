//! One sparse U-Net head (SPEC §1.3): ResBlocks with a projection shortcut and no ReLU after
//! the sum, strided encoder convolutions, transposed decoder convolutions on the encoder's
//! kernel maps, skip concatenations, and the supplementary stride-1 decoder level.

use candle_core::Tensor;
use candle_nn::VarBuilder;
use msreg_sparse_conv::{
    BatchNormConfig, SparseBatchNorm, SparseConv3d, SparseConvConfig, SparseModule as _,
    SparseTensor, sparse_batch_norm, sparse_conv3d,
};

use crate::config::UnetChannels;
use crate::error::Result;

/// A sparse convolution followed by a BatchNorm, with or without a ReLU.
#[derive(Debug, Clone)]
struct ConvBn {
    conv: SparseConv3d,
    bn: SparseBatchNorm,
}

impl ConvBn {
    fn new(
        c_in: usize,
        c_out: usize,
        conv: SparseConvConfig,
        relu: bool,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        Ok(Self {
            conv: sparse_conv3d(c_in, c_out, conv, vb.pp("conv"))?,
            bn: sparse_batch_norm(c_out, BatchNormConfig::pytorch(relu), vb.pp("bn"))?,
        })
    }

    fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<SparseTensor> {
        Ok(self.bn.forward_t(&self.conv.forward(x)?, train)?)
    }
}

/// The 1×1 projection shortcut `BN(x·W)`: a per-voxel matmul, stored in torchsparse's
/// `(1, c_in, c_out)` kernel layout.
#[derive(Debug, Clone)]
struct Projection {
    weight: Tensor,
    bn: SparseBatchNorm,
}

impl Projection {
    fn new(c_in: usize, c_out: usize, vb: VarBuilder<'_>) -> Result<Self> {
        let conv = sparse_conv3d(c_in, c_out, SparseConvConfig::submanifold(1), vb.pp("conv"))?;
        Ok(Self {
            weight: conv.weight().squeeze(0)?,
            bn: sparse_batch_norm(c_out, BatchNormConfig::pytorch(false), vb.pp("bn"))?,
        })
    }

    fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<Tensor> {
        let y = x.features().matmul(&self.weight)?;
        Ok(self.bn.forward_features_t(&y, train)?)
    }
}

/// `ReLU(BN(conv(ReLU(BN(conv(x)))))) + skip(x)`, both convolutions 3³ and stride 1, in the
/// encoder's direction or transposed; `skip` is the projection when the width changes and
/// the identity otherwise. No ReLU after the sum (SPEC §1.3).
#[derive(Debug, Clone)]
struct ResBlock {
    conv1: ConvBn,
    conv2: ConvBn,
    skip: Option<Projection>,
}

impl ResBlock {
    fn new(c_in: usize, c_out: usize, transposed: bool, vb: VarBuilder<'_>) -> Result<Self> {
        let conv = if transposed {
            SparseConvConfig::transposed(3, 1)
        } else {
            SparseConvConfig::submanifold(3)
        };
        Ok(Self {
            conv1: ConvBn::new(c_in, c_out, conv, true, vb.pp("conv1"))?,
            conv2: ConvBn::new(c_out, c_out, conv, true, vb.pp("conv2"))?,
            skip: (c_in != c_out)
                .then(|| Projection::new(c_in, c_out, vb.pp("skip")))
                .transpose()?,
        })
    }

    fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<SparseTensor> {
        let y = self.conv2.forward_t(&self.conv1.forward_t(x, train)?, train)?;
        let skip = match &self.skip {
            Some(p) => p.forward_t(x, train)?,
            None => x.features().clone(),
        };
        Ok(y.with_features((y.features() + skip)?)?)
    }
}

/// `conv_in` (kernel `k`, stride `s`, BN, ReLU) then one ResBlock: TP3D's `ResNetDown`, or
/// `ResNetUp` with every 3³ convolution transposed. `conv_in` keeps the channel count when
/// it changes the resolution (SPEC §1.3).
#[derive(Debug, Clone)]
struct Level {
    conv_in: ConvBn,
    block: ResBlock,
}

impl Level {
    fn new(
        c_in: usize,
        c_out: usize,
        kernel_size: usize,
        stride: u32,
        transposed: bool,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        let c_mid = if stride > 1 { c_in } else { c_out };
        let conv = SparseConvConfig { kernel_size, stride, transposed };
        Ok(Self {
            conv_in: ConvBn::new(c_in, c_mid, conv, true, vb.pp("conv_in"))?,
            block: ResBlock::new(c_mid, c_out, transposed, vb.pp("block"))?,
        })
    }

    fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<SparseTensor> {
        self.block.forward_t(&self.conv_in.forward_t(x, train)?, train)
    }
}

/// The sparse U-Net of one head: 1 input channel in, `channels.decoder` channels out on the
/// input voxels (stride 1, same row order).
#[derive(Debug, Clone)]
pub struct SparseUnet {
    down: [Level; 4],
    up: [Level; 4],
}

impl SparseUnet {
    /// The U-Net of SPEC §1.3 with `channels`, its parameters under `vb` (`down.{0..3}`,
    /// `up.{0..3}`, each `conv_in.{conv,bn}` and `block.{conv1,conv2,skip}`).
    ///
    /// # Errors
    /// If `vb` already holds these names with other shapes.
    pub fn new(channels: UnetChannels, vb: VarBuilder<'_>) -> Result<Self> {
        let [e0, e1, e2, e3] = channels.encoder;
        let d = channels.decoder;
        let (vd, vu) = (vb.pp("down"), vb.pp("up"));
        let down = [
            Level::new(1, e0, 5, 1, false, vd.pp("0"))?,
            Level::new(e0, e1, 3, 2, false, vd.pp("1"))?,
            Level::new(e1, e2, 3, 2, false, vd.pp("2"))?,
            Level::new(e2, e3, 3, 2, false, vd.pp("3"))?,
        ];
        let up = [
            Level::new(e3, d, 3, 2, true, vu.pp("0"))?,
            Level::new(d + e2, d, 3, 2, true, vu.pp("1"))?,
            Level::new(d + e1, d, 3, 2, true, vu.pp("2"))?,
            Level::new(d + e0, d, 3, 1, true, vu.pp("3"))?,
        ];
        Ok(Self { down, up })
    }

    /// Runs the U-Net on a stride-1 tensor with one input channel; `train` selects batch
    /// statistics (and updates the running ones) or the running statistics.
    ///
    /// # Errors
    /// Engine errors (a channel mismatch, fewer than 2 voxels at some level in training).
    pub fn forward_t(&self, x: &SparseTensor, train: bool) -> Result<SparseTensor> {
        let x0 = self.down[0].forward_t(x, train)?;
        let x1 = self.down[1].forward_t(&x0, train)?;
        let x2 = self.down[2].forward_t(&x1, train)?;
        let x3 = self.down[3].forward_t(&x2, train)?;
        let u = self.up[0].forward_t(&x3, train)?;
        let u = self.up[1].forward_t(&u.cat_channels(&x2)?, train)?;
        let u = self.up[2].forward_t(&u.cat_channels(&x1)?, train)?;
        self.up[3].forward_t(&u.cat_channels(&x0)?, train)
    }
}
