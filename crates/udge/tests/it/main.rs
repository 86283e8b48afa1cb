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

use std::path::{Path, PathBuf};

/// The shared data directory, or `None` (with the reason printed) where it is absent.
/// Under CI (`CI=true`) an absent directory fails the test instead: there the data must be
/// present, and a silent skip would hide it.
pub(crate) fn shared_data() -> Option<PathBuf> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")).to_path_buf();
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but the shared data directory {} is missing",
        dir.display()
    );
    println!("skipped: no shared data at {}", dir.display());
    None
}

/// A fresh temporary directory for one test.
pub(crate) fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("msreg-udge-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
