//! The commands only the repository has: benchmarks against peers and the fixtures
//! generator (the user's commands are `msreg_cli`'s, shared with the `msreg` binary).

use std::path::{Path, PathBuf};

pub(crate) mod bench;
pub(crate) mod bench_model;
pub(crate) mod fixtures;

/// The repository root: xtask lives one level below it.
pub(crate) fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}
