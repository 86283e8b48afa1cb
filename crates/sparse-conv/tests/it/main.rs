//! Integration tests of msreg-sparse-conv (one binary, as STYLE §8 asks).
#![allow(
    clippy::unwrap_used,
    clippy::print_stdout,
    reason = "test helpers outside #[test] fns panic on failure and print timings"
)]

mod batch_norm;
mod candle_findings;
mod common;
mod conv;
mod timing;
