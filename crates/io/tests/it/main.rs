//! Integration tests of `msreg-io`, one binary for the whole crate.

// Helpers outside `#[test]` functions are test code too: a panic there is a test failure, and
// the tables they print are the point of some tests.
#![allow(
    clippy::unwrap_used,
    clippy::print_stdout,
    reason = "test binary: panics fail the test, printed tables are wanted output"
)]

mod io_real_data;
mod io_robustness;
