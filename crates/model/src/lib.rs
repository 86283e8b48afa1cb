//! # msreg-model
//!
//! The learned descriptor of msreg: MS-SVConv (SPEC §1), its hardest-contrastive loss and
//! optimiser (SPEC §2), a trainer over [`msreg_geometry::ports::PairSource`], self-describing
//! safetensors model files, and the descriptor extractor that implements
//! [`msreg_geometry::ports::DescriptorExtractor`].
//!
//! - [`config`]: the TOML model configurations (grids, shared weights, width).
//! - [`unet`], [`network`]: the sparse U-Net head and the multi-scale network.
//! - [`fpfh_input`]: the rotation-invariant point inputs an optional fusion reads.
//! - [`voxelize`]: clouds to voxels and back (the per-point gather).
//! - [`params`]: trainable parameters versus BatchNorm buffers.
//! - [`loss`], [`optim`]: the hardest-contrastive loss and SGD with momentum.
//! - [`model_file`]: safetensors files with the configuration and provenance embedded.
//! - [`interpolate`]: a trained correction shrunk toward the invariant input (WiSE-FT).
//! - [`extractor`]: [`MsSvConvExtractor`], the descriptor port.
//! - [`trainer`], [`validation`]: training over a pair source, feature-match validation.

pub mod config;
pub mod error;
pub mod extractor;
pub mod fpfh_input;
pub mod interpolate;
pub mod loss;
pub mod model_file;
pub mod network;
pub mod optim;
pub mod params;
pub mod seeded_init;
pub mod trainer;
pub mod unet;
pub mod validation;
pub mod voxelize;

pub use config::{FpfhInput, ModelConfig, UnetChannels};
pub use error::{Error, Result};
pub use extractor::MsSvConvExtractor;
pub use network::{MsSvConv, l2_normalize};
