//! # msreg-bench
//!
//! Dataset loaders, evaluation metrics and reports of the registration benchmarks. Today:
//! pictures of registrations ([`render`]) and the metrics ([`metrics`]: feature-match recall,
//! scaled registration error, RRE / RTE, the official 3DMatch registration recall with its
//! `gt.info` reader). The 3DMatch `gt.log` format is read by `msreg_geometry::io::gt_log`,
//! since training-pair sources need it too. To come: the 3DMatch / 3DLoMatch, ETH and TUM pair
//! sources, `cargo xtask eval` and its reports.

pub mod error;
pub mod metrics;
pub mod render;

pub use error::{Error, Result};
