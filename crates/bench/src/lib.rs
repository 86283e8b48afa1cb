//! # msreg-bench
//!
//! Dataset loaders and evaluation metrics of the registration benchmarks. Today: the 3DMatch
//! `gt.log` trajectory format ([`gt_log`]) and pictures of registrations ([`render`]). To come: the 3DMatch / 3DLoMatch, ETH and TUM
//! pair sources and the metrics (feature match recall, scaled registration error, RRE / RTE,
//! registration recall) with their reports.
//!
//! ```
//! let text = "0 1 60\n1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
//! let pairs = msreg_bench::gt_log::parse_gt_log(text, "gt.log").unwrap();
//! assert_eq!((pairs[0].i, pairs[0].j), (0, 1));
//! assert_eq!(pairs[0].t_i_from_j.translation.vector.x, 0.5);
//! ```

pub mod error;
pub mod gt_log;
pub mod render;

pub use error::{Error, Result};
