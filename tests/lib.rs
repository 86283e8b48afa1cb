//! Shared helpers of msreg's end-to-end tests (the tests themselves are in `e2e/`).

use std::path::PathBuf;

/// The real data set at `../shared/data` beside the repository, if present.
///
/// A test that needs it calls this first: when the data is absent it fails under `CI=true`
/// (CI always has the data, so absence there is a broken setup) and otherwise prints why it
/// is skipped and returns `None`, so that a user's fresh clone still passes.
///
/// # Panics
/// When the data is absent and `CI=true`.
pub fn shared_data(test: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{test}: {} is missing, and CI=true requires it",
        dir.display()
    );
    #[allow(clippy::print_stderr, reason = "a skipped test says why")]
    {
        eprintln!("{test}: skipped, {} not found", dir.display());
    }
    None
}
