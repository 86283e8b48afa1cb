//! Integration tests of `msreg-udge`, one binary for the whole crate: generated pairs on the
//! real scans of `shared/data`, the sources, the loader and the preview.

// Helpers outside `#[test]` functions are test code too: a panic there is a test failure,
// and the measurements they print are the point of the throughput test.
#![allow(
    clippy::unwrap_used,
    clippy::print_stdout,
    reason = "test binary: panics fail the test, printed measurements are wanted output"
)]

mod bad_input;
mod check;
mod presets;
mod real_scans;
mod sources;
mod throughput;

use std::path::PathBuf;

/// The shared data directory (`msreg_tests::shared_data`: skips with a reason, fails under
/// `CI=true`).
pub(crate) use msreg_tests::shared_data;

/// A fresh temporary directory for one test.
pub(crate) fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("msreg-udge-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
