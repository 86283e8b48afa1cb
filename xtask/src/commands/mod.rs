//! One module per command.

use std::path::{Path, PathBuf};

pub(crate) mod bench;
pub(crate) mod bench_model;
pub(crate) mod demo;
pub(crate) mod eval;
pub(crate) mod fixtures;
pub(crate) mod model_info;
pub(crate) mod register;
pub(crate) mod train;
pub(crate) mod udge_preview;

/// The repository root: xtask lives one level below it.
pub(crate) fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}
