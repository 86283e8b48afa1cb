//! The training pair sources behind [`msreg_geometry::ports::PairSource`]: UDGE pairs from a
//! user's unlabelled scans ([`UnlabelledScans`]), ModelNet-like pre-training shapes
//! ([`SyntheticShapes`]), supervised 3DMatch-style pairs ([`SupervisedPairs`]), pairs of
//! simulated depth scans of procedural rooms ([`SimulatedScans`]), and the concatenation of
//! sources ([`Concat`]).

mod cache;
mod procedural;
mod simulated;
mod supervised;
mod synthetic;
mod unlabelled;

use msreg_geometry::PointCloud;
use nalgebra::Point3;
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;

pub use procedural::procedural_shape;
pub use simulated::{SimulatedOptions, SimulatedScans, load_meshes};
pub use supervised::{SupervisedConfig, SupervisedPairs, SupervisedSample};
pub use synthetic::{ModelNetClasses, ModelNetSplit, ShapeKind, ShapeOptions, SyntheticShapes};
pub use unlabelled::{ScanOptions, SensorPosition, UnlabelledScans};

use crate::error::{Error, Result};

/// How a source rescales each cloud before making pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Normalization {
    /// Keep the cloud's coordinates (metric scans).
    None,
    /// As ModelNet's `pc_normalize`: subtract the centroid, divide by the largest distance
    /// to it, so the cloud fills the unit sphere.
    UnitSphere,
}

impl Normalization {
    /// Applies the normalisation to `cloud` and to `extra` points (a sensor position).
    ///
    /// # Errors
    /// [`Error::EmptyCloud`] for an empty cloud; [`Error::InvalidConfig`]-free otherwise
    /// except [`Error::Geometry`] for a cloud whose points all coincide (no scale).
    pub fn apply(self, cloud: PointCloud, extra: &mut [Point3<f32>]) -> Result<PointCloud> {
        match self {
            Self::None => Ok(cloud),
            Self::UnitSphere => {
                let centroid = cloud.centroid().ok_or(Error::EmptyCloud { op: "normalize" })?;
                let c = centroid.cast::<f32>();
                let radius =
                    cloud.positions().iter().map(|p| (p - c).norm()).fold(0.0f32, f32::max);
                if !(radius > 0.0 && radius.is_finite()) {
                    return Err(msreg_geometry::Error::InvalidParameter {
                        op: "normalize",
                        name: "cloud",
                        value: format!("radius {radius}"),
                        reason: "all points coincide: the cloud has no scale",
                    }
                    .into());
                }
                let map = |p: &Point3<f32>| Point3::from((p - c) / radius);
                for e in extra.iter_mut() {
                    *e = map(e);
                }
                let mut out = PointCloud::new(cloud.positions().iter().map(map).collect());
                if let Some(n) = cloud.normals() {
                    out.set_normals(n.to_vec())?;
                }
                if let Some(col) = cloud.colors() {
                    out = out.with_colors(col.to_vec())?;
                }
                Ok(out)
            }
        }
    }
}

/// The RNG of pair `index` under `seed`: one ChaCha stream per index, so pairs are
/// independent of each other and of the order they are asked for.
pub fn pair_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}

/// `Err(IndexOutOfRange)` unless `index < len`.
/// The pairs of `first`, then those of `second`: e.g. simulated scans before a user's scans,
/// so that validation, which takes the last pairs, stays on the real scans.
#[derive(Debug)]
pub struct Concat<A, B> {
    /// The first pairs.
    pub first: A,
    /// The pairs after them.
    pub second: B,
}

impl<A, B> msreg_geometry::ports::PairSource for Concat<A, B>
where
    A: msreg_geometry::ports::PairSource<Error = Error>,
    B: msreg_geometry::ports::PairSource<Error = Error>,
{
    type Error = Error;

    fn len(&self) -> usize {
        self.first.len() + self.second.len()
    }

    fn pair(&self, index: usize, seed: u64) -> Result<msreg_geometry::ports::TrainingPair> {
        let n = self.first.len();
        if index < n { self.first.pair(index, seed) } else { self.second.pair(index - n, seed) }
    }
}

fn check_index(index: usize, len: usize) -> Result<()> {
    if index < len { Ok(()) } else { Err(Error::IndexOutOfRange { index, len }) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_sphere_normalisation_centres_and_scales() {
        let cloud = PointCloud::new(vec![Point3::new(1.0, 1.0, 1.0), Point3::new(3.0, 1.0, 1.0)]);
        let mut sensor = [Point3::new(2.0, 1.0, 1.0)];
        let out = Normalization::UnitSphere.apply(cloud, &mut sensor).unwrap();
        assert_eq!(out.positions(), &[Point3::new(-1.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)]);
        assert_eq!(sensor[0], Point3::origin());
        let flat = PointCloud::new(vec![Point3::new(1.0, 1.0, 1.0); 3]);
        assert!(Normalization::UnitSphere.apply(flat, &mut []).is_err());
    }

    #[test]
    fn pair_streams_differ_by_index_and_repeat_by_seed() {
        use rand::Rng as _;
        let a: u64 = pair_rng(1, 0).random();
        let b: u64 = pair_rng(1, 1).random();
        let c: u64 = pair_rng(1, 0).random();
        let d: u64 = pair_rng(2, 0).random();
        assert_eq!(a, c);
        assert_ne!(a, b);
        assert_ne!(a, d);
    }
}
