//! # msreg-model
//!
//! Will hold the MS-SVConv network (one sparse U-Net head applied at several voxel sizes with
//! shared weights, per-point gathering, the fusion MLP), the hardest-contrastive loss, the
//! trainer and the descriptor extractor that implements
//! `msreg_geometry::ports::DescriptorExtractor`. Nothing is implemented yet.
