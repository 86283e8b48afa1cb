//! # msreg-viz
//!
//! Pictures and charts: adapters that draw the domain types and the results of an
//! evaluation, outside the domain crate and the evaluation harness.
//!
//! - [`plot`]: charts of results (FMR against τ2, success per scene, inlier-ratio
//!   histograms) drawn from one layout as SVG and PNG;
//! - [`render`]: pictures of registrations (the clouds before and after, in panels that
//!   share one camera, with the errors written in the image).
//!
//! Text in the PNGs is an 8 × 8 bitmap font, so nothing here needs a system font.

pub mod error;
mod glyphs;
pub mod plot;
pub mod render;

pub use error::{Error, Result};
