//! # msreg-robust
//!
//! Robust estimators and refiners that implement the ports of `msreg-geometry`:
//!
//! - [`kabsch()`] / [`kabsch_weighted`]: least-squares rigid alignment of matched points;
//! - [`Ransac`]: Open3D-style feature-matching RANSAC
//!   ([`RobustEstimator`](msreg_geometry::ports::RobustEstimator)), parallel and reproducible
//!   from its seed on any thread count;
//! - [`Icp`]: point-to-point and point-to-plane ICP
//!   ([`Refiner`](msreg_geometry::ports::Refiner)).
//!
//! - [`Teaser`]: TEASER (scale, max-clique, GNC-TLS rotation, adaptive-voting translation),
//!   exposing each stage's inliers;
//! - [`Fgr`]: Fast Global Registration as in the reference evaluation (Geman–McClure IRLS);
//! - [`Sc2`]: SC²-PCR, seeds and consensus sets by second-order spatial compatibility, for
//!   matches with very few inliers (low overlap);
//! - [`Mac`]: MAC, one hypothesis per maximal clique of the second-order compatibility
//!   graph, for the same (low overlap).
//!
//! ```
//! use msreg_geometry::MatchedPoints;
//! use msreg_geometry::ports::RobustEstimator as _;
//! use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
//! use msreg_robust::{Ransac, RansacConfig};
//! use nalgebra::{Isometry3, Point3, Vector3};
//!
//! // 200 points on a deterministic 3-D spiral, moved by a known motion; every third match
//! // is replaced by a wrong target.
//! let truth = Isometry3::new(Vector3::new(0.5, -0.2, 1.0), Vector3::new(0.1, 0.8, -0.3));
//! let src: Vec<Point3<f64>> = (0..200)
//!     .map(|i| {
//!         let a = i as f64 * 0.7;
//!         Point3::new(a.cos() * (1.0 + 0.01 * i as f64), a.sin(), 0.01 * i as f64)
//!     })
//!     .collect();
//! let tgt: Vec<Point3<f64>> = src
//!     .iter()
//!     .enumerate()
//!     .map(|(i, p)| if i % 3 == 0 { Point3::new(0.0, 0.0, i as f64 * 0.05) } else { truth * p })
//!     .collect();
//! let matches = MatchedPoints::new(src, tgt)?;
//!
//! let ransac = Ransac::new(RansacConfig {
//!     edge_length_ratio: Some(0.9),
//!     seed: 42,
//!     ..RansacConfig::open3d(0.05)
//! })?;
//! let estimate = ransac.estimate(&matches)?;
//! assert!(estimate.valid);
//! assert!(rotation_error_deg(&estimate.t_tgt_from_src, &truth) < 1e-3);
//! assert!(translation_error_m(&estimate.t_tgt_from_src, &truth) < 1e-4);
//! assert_eq!(estimate.inliers.len(), 200 - 67);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod compatibility;
pub mod error;
pub mod fgr;
pub mod icp;
pub mod kabsch;
pub mod mac;
pub mod ransac;
pub mod sc2;
pub mod teaser;
#[cfg(any(test, feature = "testkit"))]
pub mod testkit;

pub use error::{Error, Result};
pub use fgr::{Fgr, FgrConfig, FgrOutcome};
pub use icp::{Icp, IcpConfig, IcpMethod};
pub use kabsch::{kabsch, kabsch_weighted};
pub use mac::{Mac, MacConfig};
pub use ransac::{Ransac, RansacConfig, RansacOutcome};
pub use sc2::{Sc2, Sc2Config};
pub use teaser::{
    MaxCliqueMode, RotationTimGraph, ScaleMode, StageTimings, Teaser, TeaserConfig, TeaserOutcome,
};
