//! # msreg-sparse-conv
//!
//! The engine under MS-SVConv: sparse 3-D convolution on candle with our own CPU kernels.
//!
//! - [`coords`]: signed (batch, x, y, z) voxel coordinates packed into sorted `u64` keys.
//! - [`kernel_map`]: rulebooks built by a parallel merge-join and cached per
//!   (coordinate set, kernel, stride), reused by the matching transposed convolution.
//! - [`tensor::SparseTensor`]: a sorted voxel set, an `N × C` candle feature tensor, a stride.
//! - [`conv`]: the fused gather-GEMM-scatter convolution as a candle `CustomOp2` with
//!   hand-written data and weight gradients, multi-threaded over disjoint output rows
//!   (in `f32` on AVX2 CPUs, gather, multiply-add and scatter in one AVX2 kernel);
//!   [`conv_slow`] is the reference built from candle ops.
//! - [`batch_norm`]: a fused BatchNorm(+ReLU) over the active voxels with its backward.
//! - [`layers`]: candle-nn style layers built from a `VarBuilder`.
//!
//! Semantics follow torchsparse v1.2 (SPEC §1.4): kernel offsets in its `KernelRegion` order
//! (x fastest for odd kernels, z fastest for even ones), strided
//! outputs at `floor(c / 2s)·2s`, transposed convolutions on the encoder's kernel map.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use candle_nn::{VarBuilder, VarMap};
//! use msreg_sparse_conv::{
//!     SparseConvConfig, SparseModule as _, SparseTensor, VoxelCoord, sparse_conv3d,
//! };
//!
//! # fn main() -> msreg_sparse_conv::Result<()> {
//! let coords: Vec<VoxelCoord> = (0..4).map(|i| VoxelCoord::new(0, i, -i, 0)).collect();
//! let x = SparseTensor::new(&coords, Tensor::ones((4, 2), DType::F32, &Device::Cpu)?)?;
//! let varmap = VarMap::new();
//! let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
//! let down = sparse_conv3d(2, 8, SparseConvConfig::strided(3, 2), vb.pp("down"))?;
//! let up = sparse_conv3d(8, 8, SparseConvConfig::transposed(3, 2), vb.pp("up"))?;
//! let coarse = down.forward(&x)?;
//! assert_eq!(coarse.tensor_stride(), 2);
//! let fine = up.forward(&coarse)?; // reuses the encoder's kernel map
//! assert_eq!((fine.len(), fine.tensor_stride(), fine.channels()?), (4, 1, 8));
//! assert_eq!(x.cache().num_maps(), 1);
//! # Ok(())
//! # }
//! ```

pub mod batch_norm;
mod batch_norm_cpu;
// The benchmark harness (`cargo xtask bench sparse-conv`, the timing test) is not part of the
// convolution's API: a user of the layers does not build it.
#[cfg(feature = "bench")]
pub mod bench;
pub mod conv;
mod conv_cpu;
pub mod conv_slow;
pub mod coords;
pub mod error;
mod fused;
pub mod kernel_map;
pub mod layers;
mod matmul;
mod simd;
pub mod tensor;

pub use batch_norm::{StatsSource, batch_norm_relu, batch_norm_relu_slow, batch_stats};
pub use conv::{ConvDirection, sparse_conv, sparse_conv_data_grad, sparse_conv_weight_grad};
pub use conv_slow::sparse_conv_slow;
pub use coords::{CoordSet, VoxelCoord};
pub use error::{Error, Result};
pub use kernel_map::{KernelMap, KernelMapCache, MapKey, kernel_offsets};
pub use layers::{
    BatchNormConfig, ConvPlan, SparseBatchNorm, SparseConv3d, SparseConvConfig, SparseModule,
    plan_conv, sparse_batch_norm, sparse_conv3d,
};
pub use matmul::Scalar;
pub use tensor::SparseTensor;
