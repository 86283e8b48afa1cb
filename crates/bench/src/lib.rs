//! # msreg-bench
//!
//! Will hold the 3DMatch / 3DLoMatch, ETH and TUM loaders and the evaluation metrics (feature
//! match recall, scaled registration error, RRE / RTE, registration recall) with their
//! reports. Nothing is implemented yet.
