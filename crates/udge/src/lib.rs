//! # msreg-udge
//!
//! UDGE (Unsupervised Data GEneration): training pairs with exactly known correspondences,
//! made from single scans.
#![allow(missing_docs)]

pub mod error;
pub mod param;
pub mod tracked;
pub mod transforms;

pub use error::{Error, Result};
