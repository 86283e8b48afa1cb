//! # msreg-sparse-conv
//!
//! Will hold the engine under MS-SVConv: a sparse voxel tensor (signed integer coordinates
//! packed into sorted u64 keys, features as a candle `Tensor`, a tensor stride), rulebooks
//! (kernel maps) cached per coordinate set, kernel size and stride, and candle `CustomOp`s
//! with hand-written forward and backward passes for submanifold, strided and transposed
//! convolutions plus a fused BatchNorm+ReLU. Nothing is implemented yet.
