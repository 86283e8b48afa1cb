//! # msreg-geometry
//!
//! The centre of msreg's hexagon: the domain types (point clouds, descriptors,
//! correspondences, rigid transforms), the [`ports`] every pipeline stage implements, and the
//! geometric building blocks that need no learning. It reads and writes no file: the file
//! formats are adapters of their own, in `msreg-io`.
//!
//! ```
//! use msreg_geometry::{PointCloud, transform::rotation_error_deg};
//! use nalgebra::{Isometry3, Point3, Vector3};
//!
//! let cloud = PointCloud::new(vec![Point3::new(1.0, 0.0, 0.0)]);
//! let t_b_from_a = Isometry3::new(Vector3::zeros(), Vector3::z() * 0.5);
//! let moved = cloud.transformed(&t_b_from_a);
//! assert!((moved.positions()[0].y - 0.5f32.sin()).abs() < 1e-6);
//! assert!(rotation_error_deg(&t_b_from_a, &Isometry3::identity()) > 28.0);
//! ```

pub mod cloud;
pub mod correspondence;
pub mod descriptors;
pub mod error;
pub mod fpfh;
pub mod matcher;
pub mod neighbors;
pub mod normals;
pub mod ports;
pub mod raycast;
pub mod synthetic;
pub mod transform;
pub mod visibility;
pub mod voxel;

pub use cloud::PointCloud;
pub use correspondence::{Correspondence, MatchedPoints};
pub use descriptors::Descriptors;
pub use error::{Error, Result};
