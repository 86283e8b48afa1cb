//! Random crops (../shared/SPEC.md §3.3): a randomly oriented cube (`CubeCrop`), a sphere
//! and a randomly oriented ellipsoid, each around a random centre.

use msreg_geometry::voxel::{VoxelMode, voxelize};
use nalgebra::{Matrix3, Point3, Vector3};
use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::rotation::Random3AxisRotation;
use super::{Transform, non_empty};
use crate::error::{Result, invalid};
use crate::param::{Scalar, ValidRange};
use crate::tracked::TrackedCloud;

/// How a crop picks its centre: grid-sample the cloud at `grid_m` and take a random point
/// of a uniformly random voxel, so that dense regions (near a scanner) are not favoured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropCenter {
    grid_m: f32,
}

impl CropCenter {
    /// Centres drawn per voxel of `grid_m` metres (the reference's `grid_size_center`,
    /// 0.01 by default, 0.02 for ETH).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] unless `grid_m` is positive and finite.
    pub fn new(grid_m: f32) -> Result<Self> {
        if !(grid_m > 0.0 && grid_m.is_finite()) {
            return Err(invalid("crop.center_grid_m", grid_m, "must be positive and finite"));
        }
        Ok(Self { grid_m })
    }

    /// A centre: a point of `cloud`.
    ///
    /// # Errors
    /// [`crate::Error::EmptyCloud`] for an empty cloud; [`crate::Error::Geometry`] if the
    /// cloud cannot be voxelised (non-finite points, a span too wide for the grid).
    pub fn pick(&self, cloud: &TrackedCloud, rng: &mut ChaCha8Rng) -> Result<Point3<f32>> {
        non_empty(cloud, "crop")?;
        let v = voxelize(cloud.cloud(), self.grid_m, VoxelMode::Representative)?;
        let voxel = rng.random_range(0..v.representative.len()) as u32;
        let members: Vec<usize> = v
            .point_to_voxel
            .iter()
            .enumerate()
            .filter(|&(_, &w)| w == voxel)
            .map(|(i, _)| i)
            .collect();
        let row = members[rng.random_range(0..members.len())];
        Ok(cloud.cloud().positions()[row])
    }
}

/// One drawn crop region: points `p` with `shape(R (p − centre))` inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropRegion {
    /// The centre, a point of the cloud.
    pub center: Point3<f32>,
    /// The rotation applied to offsets before the shape test.
    pub rotation: Matrix3<f64>,
    /// Half-extents along the rotated axes, metres (a cube has three equal ones; a sphere
    /// uses the first).
    pub half_extents_m: Vector3<f64>,
    /// The shape.
    pub shape: CropShape,
}

/// The shape of a [`CropRegion`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CropShape {
    /// `|x_a| < h_a` on every axis (strictly).
    Box,
    /// `Σ (x_a / h_a)² < 1`.
    Ellipsoid,
}

impl CropRegion {
    /// Whether `p` lies strictly inside.
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let local = self.rotation * (p - self.center).cast::<f64>();
        match self.shape {
            CropShape::Box => (0..3).all(|a| local[a].abs() < self.half_extents_m[a]),
            CropShape::Ellipsoid => local.component_div(&self.half_extents_m).norm_squared() < 1.0,
        }
    }

    fn crop(&self, op: &'static str, cloud: &TrackedCloud) -> Result<TrackedCloud> {
        cloud.retain(op, |p| self.contains(p))
    }
}

/// The reference's `CubeCrop`: keeps the points whose offsets from a random centre, rotated
/// by a random [`Random3AxisRotation`], lie strictly inside `(−c, c)³`. Coordinates are
/// not changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeCrop {
    half_size_m: Scalar,
    center: CropCenter,
    rotation: Random3AxisRotation,
}

impl CubeCrop {
    /// A cube of half-size `half_size_m` (a 10 m cube is `c = 5`), oriented by per-axis
    /// angles up to `max_angle_deg` (the reference uses 180 on every axis).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a non-positive size or an angle outside [0, 360].
    pub fn new(half_size_m: Scalar, center: CropCenter, max_angle_deg: [f64; 3]) -> Result<Self> {
        half_size_m.validate("cube_crop.half_size_m", ValidRange::POSITIVE)?;
        Ok(Self { half_size_m, center, rotation: Random3AxisRotation::new(max_angle_deg)? })
    }

    /// Draws the region one application crops to.
    ///
    /// # Errors
    /// As [`CropCenter::pick`].
    pub fn draw(&self, cloud: &TrackedCloud, rng: &mut ChaCha8Rng) -> Result<CropRegion> {
        let center = self.center.pick(cloud, rng)?;
        let rotation = self.rotation.draw_matrix(rng);
        let c = self.half_size_m.sample(rng);
        Ok(CropRegion {
            center,
            rotation,
            half_extents_m: Vector3::repeat(c),
            shape: CropShape::Box,
        })
    }
}

impl Transform for CubeCrop {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        self.draw(&cloud, rng)?.crop("CubeCrop", &cloud)
    }
}

/// Keeps the points strictly within `radius_m` of a random centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereCrop {
    radius_m: Scalar,
    center: CropCenter,
}

impl SphereCrop {
    /// A ball of `radius_m`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a non-positive radius.
    pub fn new(radius_m: Scalar, center: CropCenter) -> Result<Self> {
        radius_m.validate("sphere_crop.radius_m", ValidRange::POSITIVE)?;
        Ok(Self { radius_m, center })
    }

    /// Draws the region one application crops to.
    ///
    /// # Errors
    /// As [`CropCenter::pick`].
    pub fn draw(&self, cloud: &TrackedCloud, rng: &mut ChaCha8Rng) -> Result<CropRegion> {
        let center = self.center.pick(cloud, rng)?;
        let r = self.radius_m.sample(rng);
        Ok(CropRegion {
            center,
            rotation: Matrix3::identity(),
            half_extents_m: Vector3::repeat(r),
            shape: CropShape::Ellipsoid,
        })
    }
}

impl Transform for SphereCrop {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        self.draw(&cloud, rng)?.crop("SphereCrop", &cloud)
    }
}

/// Keeps the points strictly inside a randomly oriented ellipsoid around a random centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidCrop {
    radii_m: [Scalar; 3],
    center: CropCenter,
    rotation: Random3AxisRotation,
}

impl EllipsoidCrop {
    /// Semi-axes `radii_m`, oriented by per-axis angles up to `max_angle_deg`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a non-positive radius or an angle outside [0, 360].
    pub fn new(radii_m: [Scalar; 3], center: CropCenter, max_angle_deg: [f64; 3]) -> Result<Self> {
        for (a, r) in radii_m.iter().enumerate() {
            r.validate(&format!("ellipsoid_crop.radii_m[{a}]"), ValidRange::POSITIVE)?;
        }
        Ok(Self { radii_m, center, rotation: Random3AxisRotation::new(max_angle_deg)? })
    }

    /// Draws the region one application crops to.
    ///
    /// # Errors
    /// As [`CropCenter::pick`].
    pub fn draw(&self, cloud: &TrackedCloud, rng: &mut ChaCha8Rng) -> Result<CropRegion> {
        let center = self.center.pick(cloud, rng)?;
        let rotation = self.rotation.draw_matrix(rng);
        let r = self.radii_m.map(|s| s.sample(rng));
        Ok(CropRegion {
            center,
            rotation,
            half_extents_m: Vector3::from(r),
            shape: CropShape::Ellipsoid,
        })
    }
}

impl Transform for EllipsoidCrop {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        self.draw(&cloud, rng)?.crop("EllipsoidCrop", &cloud)
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::PointCloud;
    use rand::SeedableRng as _;

    use super::*;
    use crate::Error;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn cube_crop_keeps_exactly_the_points_inside_the_rotated_cube() {
        let base = uniform_cube(30_000, 0.0, 4.0, 1);
        let crop =
            CubeCrop::new(Scalar::Fixed(0.8), CropCenter::new(0.05).unwrap(), [180.0; 3]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut tilted = 0;
        for _ in 0..20 {
            let mut replay = rng.clone();
            let region = crop.draw(&base, &mut replay).unwrap();
            let out = crop.apply(base.clone(), &mut rng).unwrap();
            let inside = base.cloud().positions().iter().filter(|p| region.contains(p)).count();
            assert_eq!(out.len(), inside);
            for p in out.cloud().positions() {
                let local = region.rotation * (p - region.center).cast::<f64>();
                assert!(local.amax() < 0.8, "{local} outside the cube");
            }
            assert!(base.cloud().positions().contains(&region.center));
            // An axis-aligned cube of the same size would keep other points.
            let aligned = base
                .cloud()
                .positions()
                .iter()
                .filter(|p| (*p - region.center).amax() < 0.8)
                .count();
            tilted += usize::from(aligned != inside);
            // Coordinates are unchanged: every output point is a base point with its id.
            for (p, &id) in out.cloud().positions().iter().zip(out.ids()) {
                assert_eq!(*p, base.cloud().positions()[id as usize]);
            }
        }
        assert!(tilted >= 18, "the cube is not rotated ({tilted}/20)");
    }

    #[test]
    fn centres_are_uniform_over_voxels_not_points() {
        // 10 000 points in one voxel and 99 points in 99 other voxels: a per-point draw
        // would pick the dense voxel 99 % of the time, a per-voxel draw 1 %.
        let mut pts: Vec<Point3<f32>> =
            (0..10_000).map(|i| Point3::new(0.0, 0.0, i as f32 * 1e-5)).collect();
        pts.extend((1..100).map(|i| Point3::new(i as f32, 0.0, 0.0)));
        let cloud = TrackedCloud::new(PointCloud::new(pts)).unwrap();
        let centre = CropCenter::new(0.5).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let dense = (0..1000).filter(|_| centre.pick(&cloud, &mut rng).unwrap().x == 0.0).count();
        assert!(dense < 30, "dense voxel picked {dense}/1000 times");
    }

    #[test]
    fn sphere_and_ellipsoid_crops_respect_their_shapes() {
        let base = uniform_cube(20_000, -2.0, 2.0, 4);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sphere =
            SphereCrop::new(Scalar::uniform(0.5, 1.0), CropCenter::new(0.1).unwrap()).unwrap();
        let mut replay = rng.clone();
        let region = sphere.draw(&base, &mut replay).unwrap();
        let out = sphere.apply(base.clone(), &mut rng).unwrap();
        let r = region.half_extents_m.x as f32;
        assert!((0.5..1.0).contains(&r));
        assert!(out.cloud().positions().iter().all(|p| (p - region.center).norm() < r));
        let expected =
            base.cloud().positions().iter().filter(|p| (*p - region.center).norm() < r).count();
        assert_eq!(out.len(), expected);

        let ell = EllipsoidCrop::new(
            [Scalar::Fixed(1.5), Scalar::Fixed(0.3), Scalar::Fixed(0.3)],
            CropCenter::new(0.1).unwrap(),
            [180.0; 3],
        )
        .unwrap();
        let mut replay = rng.clone();
        let region = ell.draw(&base, &mut replay).unwrap();
        let out = ell.apply(base.clone(), &mut rng).unwrap();
        // Elongated: the kept points spread far more along the long axis than across it.
        let long = region.rotation.row(0).transpose();
        let across = region.rotation.row(1).transpose();
        let spread = |axis: &Vector3<f64>| {
            out.cloud()
                .positions()
                .iter()
                .map(|p| (p - region.center).cast::<f64>().dot(axis).abs())
                .fold(0.0, f64::max)
        };
        assert!(
            spread(&long) > 0.8 && spread(&across) < 0.3,
            "{} {}",
            spread(&long),
            spread(&across)
        );
    }

    #[test]
    fn a_crop_that_leaves_nothing_is_an_error() {
        // A single point is the centre; a crop always keeps it, so a two-point cloud far
        // apart with a tiny sphere keeps one point, and an empty cloud is an error.
        let empty = TrackedCloud::new(PointCloud::default()).unwrap();
        let sphere = SphereCrop::new(Scalar::Fixed(0.1), CropCenter::new(0.1).unwrap()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!(matches!(sphere.apply(empty, &mut rng), Err(Error::EmptyCloud { .. })));
        let region = CropRegion {
            center: Point3::new(100.0, 0.0, 0.0),
            rotation: Matrix3::identity(),
            half_extents_m: Vector3::repeat(0.1),
            shape: CropShape::Box,
        };
        let far = uniform_cube(10, 0.0, 1.0, 1);
        assert!(matches!(region.crop("CubeCrop", &far), Err(Error::NothingLeft { input: 10, .. })));
        assert!(
            CubeCrop::new(Scalar::Fixed(0.0), CropCenter::new(0.1).unwrap(), [180.0; 3]).is_err()
        );
        assert!(CropCenter::new(-1.0).is_err());
    }
}
