//! The UDGE transforms (../shared/SPEC.md §3.3), each seeded by the caller's RNG and each
//! keeping the base ids of its points ([`TrackedCloud`]).
//!
//! ## Design
//! A transform is a value built from validated parameters; random parameters
//! ([`crate::param::Scalar`]) are re-drawn on every [`Transform::apply`], as the reference's
//! `RandomParamTransform` does. Pipelines are [`Compose`] and [`Lottery`] values, built from
//! TOML by [`crate::presets`].

mod crop;
mod dropout;
mod grid;
mod lottery;
mod noise;
mod periodic;
mod resample;
mod rotation;
mod scale;
mod view;

use rand_chacha::ChaCha8Rng;

pub use crop::{CropCenter, CubeCrop, EllipsoidCrop, SphereCrop};
pub use dropout::FixedSphereDropout;
pub use grid::{GridMode, GridSampling};
pub use lottery::{Compose, Identity, Lottery};
pub use noise::RandomNoise;
pub use periodic::PeriodicSampling;
pub use resample::FixedPoints;
pub use rotation::{AxisRotation, Random3AxisRotation};
pub use scale::RandomScaleAnisotropic;
pub use view::VirtualView;

use crate::error::Result;
use crate::tracked::TrackedCloud;

/// One step of a UDGE pipeline.
pub trait Transform: std::fmt::Debug + Send + Sync {
    /// Transforms `cloud`, drawing any randomness from `rng` (the same RNG state gives the
    /// same output).
    ///
    /// # Errors
    /// [`crate::Error::NothingLeft`] when the transform removes every point,
    /// [`crate::Error::EmptyCloud`] for an empty input where the transform needs points, and
    /// [`crate::Error::NoSensor`] for a sensor-centred transform on a cloud without one.
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud>;
}

impl<T: Transform + ?Sized> Transform for Box<T> {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        (**self).apply(cloud, rng)
    }
}

/// A standard normal sample (Box–Muller; `rand_distr` is not worth a dependency for this).
pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng as _;
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// `Err(EmptyCloud)` for an empty cloud.
pub(crate) fn non_empty(cloud: &TrackedCloud, op: &'static str) -> Result<()> {
    if cloud.is_empty() { Err(crate::Error::EmptyCloud { op }) } else { Ok(()) }
}

#[cfg(test)]
pub(crate) mod test_clouds {
    use msreg_geometry::PointCloud;
    use nalgebra::Point3;
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use crate::tracked::TrackedCloud;

    /// `n` points uniform in `[lo, hi)³`.
    pub(crate) fn uniform_cube(n: usize, lo: f32, hi: f32, seed: u64) -> TrackedCloud {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(lo..hi),
                    rng.random_range(lo..hi),
                    rng.random_range(lo..hi),
                )
            })
            .collect();
        TrackedCloud::new(PointCloud::new(pts)).unwrap()
    }
}
