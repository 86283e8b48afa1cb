//! End-to-end registration of the real pairs with ground truth in ../shared/data, and of the
//! synthetic demo pair, with the classical pipeline (FPFH + RANSAC + ICP), the shipped object
//! model against FPFH on the bunny, and the evaluation harness (`msreg_bench::eval`) on a two-pair
//! fixture.
#![allow(
    clippy::unwrap_used,
    clippy::print_stdout,
    reason = "tests: a panic is a failure, and the printed errors explain it"
)]

mod eval;
mod golden;
mod learned_bunny;
mod real_pairs;
mod synthetic;
