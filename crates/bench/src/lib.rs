//! # msreg-bench
//!
//! Dataset loaders, evaluation metrics and reports of the registration benchmarks. Today:
//! pictures of registrations ([`render`]); the 3DMatch `gt.log` format is read by
//! `msreg_geometry::io::gt_log`, since training-pair sources need it too. To come: the 3DMatch / 3DLoMatch, ETH and TUM
//! pair sources and the metrics (feature match recall, scaled registration error, RRE / RTE,
//! registration recall) with their reports.
//!

pub mod error;
pub mod render;

pub use error::{Error, Result};
