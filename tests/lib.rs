//! Shared helpers of msreg's tests (the end-to-end tests themselves are in `e2e/`). The
//! library has no dependencies, so every crate's tests can use it.

use std::path::PathBuf;

/// The real data set at `../shared/data` beside the repository, if present.
///
/// A test that needs it calls this first: when the data is absent it fails under `CI=true`
/// (CI always has the data, so absence there is a broken setup) and otherwise prints why it
/// is skipped and returns `None`, so that a user's fresh clone still passes.
///
/// # Panics
/// When the data is absent and `CI=true`.
pub fn shared_data() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but the shared data directory {} is missing",
        dir.display()
    );
    #[allow(clippy::print_stderr, reason = "a skipped test says why")]
    {
        eprintln!("skipped: no shared data at {}", dir.display());
    }
    None
}
