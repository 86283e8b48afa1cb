//! # msreg-udge
//!
//! UDGE (unsupervised data generation, ../shared/SPEC.md §3): training pairs with exactly
//! known correspondences, made from single scans, so that the descriptor can be fine-tuned
//! on a new dataset without ground-truth poses. Plus the pair sources that feed training,
//! all behind [`msreg_geometry::ports::PairSource`].
//!
//! - [`transforms`]: the seeded transforms (crops, sensor dropout, periodic sampling,
//!   lottery, resampling, noise, rotation, scale, grid, and our virtual re-scan from a
//!   turned viewpoint), each keeping the base ids of its points ([`tracked::TrackedCloud`])
//!   so that pairs survive subsampling.
//! - [`pair`]: the reference pair synthesis: two independent crops of one cloud, positives
//!   from a random ball, independent augmentation, positives tracked and capped.
//! - [`presets`]: the TOML configurations (`configs/udge/*.toml`) for 3DMatch, ETH, TUM and
//!   ModelNet.
//! - [`sources`]: [`sources::UnlabelledScans`] (a user's own scans),
//!   [`sources::SyntheticShapes`] (ModelNet-like pre-training) and
//!   [`sources::SupervisedPairs`] (3DMatch-style folders with `gt.log`).
//! - [`loader`]: a prefetching, bounded, deterministic batch loader; [`preview`]: pairs as
//!   coloured PLY files.
//!
//! ```
//! use msreg_geometry::ports::PairSource as _;
//! use msreg_udge::presets::{Preset, UdgeConfig};
//! use msreg_udge::sources::{ShapeOptions, SyntheticShapes};
//!
//! // Pre-training pairs from procedural shapes, with the ModelNet preset.
//! let options = ShapeOptions {
//!     points_per_shape: 10_000,
//!     procedural_shapes: 1000,
//!     indoor_scenes: 0,
//!     cache_shapes: 8,
//!     shape_seed: 0,
//! };
//! let shapes = SyntheticShapes::new(UdgeConfig::preset(Preset::ModelNet)?, options)?;
//! assert_eq!(shapes.len(), 1000);
//! let pair = shapes.pair(3, 42)?;
//! assert!(!pair.positives.is_empty());
//! // Every positive indexes both clouds; the same (index, seed) gives the same pair.
//! assert!(pair.positives.iter().all(|c| (c.src as usize) < pair.src.len()
//!     && (c.tgt as usize) < pair.tgt.len()));
//! assert_eq!(shapes.pair(3, 42)?, pair);
//! # Ok::<(), msreg_udge::Error>(())
//! ```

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
