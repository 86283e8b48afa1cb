//! Integration tests of `msreg-bench`, one binary for the crate:
//!
//! - [`loaders_fixture`]: every loader on small folders the test writes itself (hand-checked
//!   poses, missing files, depth back-projection);
//! - [`loaders_real`]: the loaders on the real dataset folders of ../shared/data (skipped,
//!   with a message, when it is absent).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stdout,
    reason = "tests: a panic is a failure, and printed counts explain it"
)]

mod loaders_fixture;
mod loaders_real;

/// A fresh, empty temporary folder for one test.
pub(crate) fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("msreg-bench-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
