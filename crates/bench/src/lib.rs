//! # msreg-bench
//!
//! The evaluation harness of the registration benchmarks:
//!
//! - [`datasets`]: loaders turning 3DMatch / 3DLoMatch / ETH (Fontana and 4-scene) / TUM /
//!   RGB-D / scan folders into pair lists with ground truth, absent files reported;
//! - [`metrics`]: feature-match recall, scaled registration error, RRE / RTE, the official
//!   3DMatch registration recall with its `gt.info` reader, per-stage times;
//! - [`report`]: per-pair results, their per-scene aggregation and the Markdown table;
//! - [`perturb`]: seeded perturbations of pairs (rotation, density, noise, overlap) with the
//!   ground truth kept exact, for robustness sweeps;
//! - [`splits`]: the fixed train / validation / test split of a data folder, and the check
//!   that a pair is not made of scans a model trained on;
//! - [`eval`]: the evaluation engine (`cargo xtask eval`, `msreg eval`): every pair through
//!   the `msreg` pipeline's stages, a descriptor cache, resumable JSON-lines results, shards
//!   and their merge, comparison charts and robustness sweeps;
//! - [`fixtures`]: the committed synthetic fixtures, made once here for the generator and the
//!   golden tests;
//! - [`speed`]: the classical recipe timed stage by stage (`cargo xtask bench classical`).
//!
//! Charts of results and pictures of registrations (`eval`'s comparison charts and sweeps,
//! the fixture picture) are drawn by `msreg-viz`. The 3DMatch `gt.log` format is read by
//! `msreg_io::gt_log`, since training-pair sources need it too.

pub mod datasets;
pub mod error;
pub mod eval;
pub mod fixtures;
pub mod metrics;
pub mod perturb;
pub mod report;
pub mod speed;
pub mod splits;

pub use error::{Error, Result};
