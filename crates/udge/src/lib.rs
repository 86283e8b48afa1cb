//! # msreg-udge
//!
//! UDGE (Unsupervised Data GEneration): training pairs with exactly known correspondences,
//! made from single scans.
#![allow(missing_docs)]

pub mod error;
pub mod loader;
pub mod pair;
pub mod param;
pub mod presets;
pub mod preview;
pub mod sources;
pub mod tracked;
pub mod transforms;

pub use error::{Error, Result};
