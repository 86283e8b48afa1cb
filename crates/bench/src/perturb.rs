//! Seeded perturbations of evaluation pairs, with the ground truth kept exact: the robustness
//! harness of `cargo xtask eval --perturb` / `--sweep` (issue #20).
//!
//! A [`Perturbation`] is what a user asks for (`so3`, `thin:0.3`, `bands:3`, `overlap:0.2`);
//! [`perturb_pair`] turns it, for one pair and one seed, into concrete changes of the pair's
//! [`Fragment`](crate::datasets::Fragment)s:
//!
//! - rigid motions go into [`Fragment::t_applied`](crate::datasets::Fragment::t_applied) and the pair's `t_tgt_from_src` is
//!   composed with their inverse, so the ground truth stays exact (up to the f32 of the
//!   points);
//! - point-level changes (thinning, density bands, fall-off, noise, overlap crops) become
//!   [`PointEdit`]s, stored in [`Fragment::edits`](crate::datasets::Fragment::edits) and applied by
//!   [`crate::datasets::load_fragment`] to the points as read, in the file's frame, before
//!   `t_applied`. They do not move any surface, so the ground truth is unchanged by them.
//!
//! Every random choice comes from the seed, the pair's scene and id and the perturbation's
//! position in the list, so a perturbed pair is the same in every run and on every machine.

use std::fmt;

use msreg_geometry::PointCloud;
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::synthetic::random_rotation;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, Normal};

use crate::datasets::{EvalPair, load_fragment};
use crate::error::{Error, Result};

/// A change of a pair's source (or, for [`Perturbation::Overlap`], of both clouds), as asked
/// for on the command line. Distances are metres in the file's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Perturbation {
    /// A uniformly random rotation in SO(3) about the source's centroid (`so3`).
    RandomRotation,
    /// A rotation by `angle_deg` about a random axis through the source's centroid
    /// (`rotate:ANGLE`).
    Rotation {
        /// The angle, degrees, in [0, 180].
        angle_deg: f64,
    },
    /// Keeps each point with probability `keep` (`thin:KEEP`).
    RandomThinning {
        /// The kept fraction, in (0, 1].
        keep: f64,
    },
    /// Cuts the source into shells of `band_m` by distance from the sensor (the file frame's
    /// origin) and keeps one shell in `keep_one_of` (`bands:K` or `bands:K:WIDTH`): the
    /// distance rings of a laser scanner.
    SensorBands {
        /// Keep one band of this many (1 keeps everything).
        keep_one_of: u32,
        /// Width of a band, metres.
        band_m: f64,
    },
    /// As [`Perturbation::SensorBands`], by distance from a random plane through the
    /// centroid (`plane-bands:K` or `plane-bands:K:WIDTH`): a scanner's sweep lines.
    PlaneBands {
        /// Keep one band of this many (1 keeps everything).
        keep_one_of: u32,
        /// Width of a band, metres.
        band_m: f64,
    },
    /// Keeps a point at distance `d` from the sensor with probability `min(1, (d₀ / d)^e)`,
    /// `d₀` the 5th percentile of the distances (`falloff:E`): a sensor whose density falls
    /// with range.
    DistanceFalloff {
        /// The exponent `e` (2 for a constant angular resolution), positive.
        exponent: f64,
    },
    /// Adds Gaussian noise of `sigma_m` to every coordinate (`noise:SIGMA`).
    Noise {
        /// The standard deviation, metres.
        sigma_m: f64,
    },
    /// Crops source and target by two parallel planes, perpendicular to a random direction,
    /// until their overlap (see [`overlap_ratio`]) is `ratio` (`overlap:RATIO`).
    Overlap {
        /// The overlap wanted, in (0, 1).
        ratio: f64,
    },
}

/// Band width of `bands:K` and `plane-bands:K` without a width: 10 cm, four 2.5 cm voxels.
pub const DEFAULT_BAND_M: f64 = 0.1;

impl Perturbation {
    /// Parses the command-line form (`so3`, `rotate:90`, `thin:0.3`, `bands:3`,
    /// `bands:3:0.2`, `plane-bands:2`, `falloff:2`, `noise:0.005`, `overlap:0.2`).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for an unknown kind, a missing or malformed value, or a value
    /// outside its range.
    pub fn parse(spec: &str) -> Result<Self> {
        let mut parts = spec.trim().split(':');
        let kind = parts.next().unwrap_or_default();
        let values: Vec<&str> = parts.collect();
        let bad = |reason: String| Error::InvalidInput { what: "perturbation", reason };
        let number = |i: usize| -> Result<f64> {
            let text = values.get(i).ok_or_else(|| bad(format!("`{spec}` needs a value")))?;
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("`{text}` in `{spec}` is not a number")))
        };
        let arity = |n: std::ops::RangeInclusive<usize>| {
            if n.contains(&values.len()) {
                Ok(())
            } else {
                Err(bad(format!("`{spec}`: {kind} takes {n:?} values")))
            }
        };
        let bands = |plane: bool| -> Result<Self> {
            arity(1..=2)?;
            let k = number(0)?;
            if k < 1.0 || k.fract() != 0.0 || k > f64::from(u32::MAX) {
                return Err(bad(format!("`{spec}`: the band count must be a whole number ≥ 1")));
            }
            let band_m = if values.len() == 2 { number(1)? } else { DEFAULT_BAND_M };
            let keep_one_of = k as u32;
            Ok(if plane {
                Self::PlaneBands { keep_one_of, band_m }
            } else {
                Self::SensorBands { keep_one_of, band_m }
            })
        };
        let perturbation = match kind {
            "so3" => {
                arity(0..=0)?;
                Self::RandomRotation
            }
            "rotate" => {
                arity(1..=1)?;
                Self::Rotation { angle_deg: number(0)? }
            }
            "thin" => {
                arity(1..=1)?;
                Self::RandomThinning { keep: number(0)? }
            }
            "bands" => bands(false)?,
            "plane-bands" => bands(true)?,
            "falloff" => {
                arity(1..=1)?;
                Self::DistanceFalloff { exponent: number(0)? }
            }
            "noise" => {
                arity(1..=1)?;
                Self::Noise { sigma_m: number(0)? }
            }
            "overlap" => {
                arity(1..=1)?;
                Self::Overlap { ratio: number(0)? }
            }
            _ => {
                return Err(bad(format!(
                    "unknown kind `{kind}` (so3, rotate, thin, bands, plane-bands, falloff, \
                     noise, overlap)"
                )));
            }
        };
        perturbation.validate()?;
        Ok(perturbation)
    }

    /// Checks the parameters' ranges.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the parameter.
    pub fn validate(&self) -> Result<()> {
        let check = |ok: bool, reason: &str| {
            if ok {
                Ok(())
            } else {
                Err(Error::InvalidInput {
                    what: "perturbation",
                    reason: format!("{self}: {reason}"),
                })
            }
        };
        match *self {
            Self::RandomRotation => Ok(()),
            Self::Rotation { angle_deg } => {
                check((0.0..=180.0).contains(&angle_deg), "the angle must be in [0, 180] degrees")
            }
            Self::RandomThinning { keep } => {
                check(keep > 0.0 && keep <= 1.0, "the kept fraction must be in (0, 1]")
            }
            Self::SensorBands { keep_one_of, band_m }
            | Self::PlaneBands { keep_one_of, band_m } => {
                check(keep_one_of >= 1, "keep one band of at least 1")?;
                check(band_m.is_finite() && band_m > 0.0, "the band width must be positive")
            }
            Self::DistanceFalloff { exponent } => {
                check(exponent.is_finite() && exponent > 0.0, "the exponent must be positive")
            }
            Self::Noise { sigma_m } => {
                check(sigma_m.is_finite() && sigma_m >= 0.0, "sigma must be a length ≥ 0")
            }
            Self::Overlap { ratio } => {
                check(ratio > 0.0 && ratio < 1.0, "the overlap must be in (0, 1)")
            }
        }
    }
}

impl fmt::Display for Perturbation {
    /// The command-line form, which [`Perturbation::parse`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::RandomRotation => write!(f, "so3"),
            Self::Rotation { angle_deg } => write!(f, "rotate:{angle_deg}"),
            Self::RandomThinning { keep } => write!(f, "thin:{keep}"),
            Self::SensorBands { keep_one_of, band_m } => write!(f, "bands:{keep_one_of}:{band_m}"),
            Self::PlaneBands { keep_one_of, band_m } => {
                write!(f, "plane-bands:{keep_one_of}:{band_m}")
            }
            Self::DistanceFalloff { exponent } => write!(f, "falloff:{exponent}"),
            Self::Noise { sigma_m } => write!(f, "noise:{sigma_m}"),
            Self::Overlap { ratio } => write!(f, "overlap:{ratio}"),
        }
    }
}

/// A concrete, fully determined change of a cloud's points, in the file's frame. Equal edits
/// give equal clouds: every random draw comes from the edit's own seed.
#[derive(Debug, Clone, PartialEq)]
pub enum PointEdit {
    /// Keeps each point with probability `keep` (one draw per point, in file order).
    Thin {
        /// The kept fraction.
        keep: f64,
        /// The draws' seed.
        seed: u64,
    },
    /// Keeps the points whose band index `⌊(distance − offset) / band_m⌋` is a multiple of
    /// `keep_one_of`, the distance measured from `origin` (`normal: None`) or from the plane
    /// through `origin` with `normal`.
    Bands {
        /// The sensor, or a point of the plane.
        origin: Point3<f64>,
        /// The plane's unit normal; `None` measures the distance from `origin`.
        normal: Option<Vector3<f64>>,
        /// Width of a band, metres.
        band_m: f64,
        /// Keep one band of this many.
        keep_one_of: u32,
        /// Shifts the bands, metres (a random phase in `[0, band_m · keep_one_of)`).
        offset_m: f64,
    },
    /// Keeps a point at distance `d` from the origin with probability `min(1, (d₀ / d)^e)`.
    Falloff {
        /// `d₀`, metres.
        reference_m: f64,
        /// `e`.
        exponent: f64,
        /// The draws' seed.
        seed: u64,
    },
    /// Adds Gaussian noise to every coordinate.
    Noise {
        /// The standard deviation, metres.
        sigma_m: f64,
        /// The draws' seed.
        seed: u64,
    },
    /// Keeps the points `p` with `normal · p ≥ offset_m`.
    HalfSpace {
        /// The half-space's unit normal.
        normal: Vector3<f64>,
        /// Its offset along the normal, metres.
        offset_m: f64,
    },
}

impl PointEdit {
    /// The edited cloud (normals and colours follow their points).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if the edit leaves no point.
    pub fn apply(&self, cloud: &PointCloud) -> Result<PointCloud> {
        let p64 = |i: usize| cloud.position_f64(i);
        let keep: Vec<u32> = match *self {
            Self::Thin { keep, seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                (0..cloud.len() as u32).filter(|_| rng.random::<f64>() < keep).collect()
            }
            Self::Bands { origin, normal, band_m, keep_one_of, offset_m } => (0..cloud.len())
                .filter(|&i| {
                    let d = match normal {
                        Some(n) => n.dot(&(p64(i) - origin)),
                        None => (p64(i) - origin).norm(),
                    };
                    let band = ((d - offset_m) / band_m).floor() as i64;
                    band.rem_euclid(i64::from(keep_one_of)) == 0
                })
                .map(|i| i as u32)
                .collect(),
            Self::Falloff { reference_m, exponent, seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                (0..cloud.len())
                    .filter(|&i| {
                        let d = p64(i).coords.norm();
                        let p =
                            if d <= reference_m { 1.0 } else { (reference_m / d).powf(exponent) };
                        rng.random::<f64>() < p
                    })
                    .map(|i| i as u32)
                    .collect()
            }
            Self::Noise { sigma_m, seed } => {
                let normal = Normal::new(0.0, sigma_m).map_err(|e| Error::InvalidInput {
                    what: "noise sigma",
                    reason: e.to_string(),
                })?;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let moved: Vec<Point3<f32>> = cloud
                    .positions()
                    .iter()
                    .map(|p| {
                        let d = Vector3::from_fn(|_, _| normal.sample(&mut rng));
                        (p.cast::<f64>() + d).cast::<f32>()
                    })
                    .collect();
                return rebuild(cloud, moved);
            }
            Self::HalfSpace { normal, offset_m } => (0..cloud.len())
                .filter(|&i| normal.dot(&p64(i).coords) >= offset_m)
                .map(|i| i as u32)
                .collect(),
        };
        if keep.is_empty() {
            return Err(Error::InvalidInput {
                what: "perturbation",
                reason: format!("{self:?} leaves no point of {} ", cloud.len()),
            });
        }
        Ok(cloud.select(&keep)?)
    }
}

/// `cloud` with its positions replaced by `positions` (same length), attributes kept.
fn rebuild(cloud: &PointCloud, positions: Vec<Point3<f32>>) -> Result<PointCloud> {
    let mut out = PointCloud::new(positions);
    if let Some(n) = cloud.normals() {
        out = out.with_normals(n.to_vec())?;
    }
    if let Some(c) = cloud.colors() {
        out = out.with_colors(c.to_vec())?;
    }
    Ok(out)
}

/// Settings of [`perturb_pair`] that do not belong to one perturbation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerturbConfig {
    /// The run's seed.
    pub seed: u64,
    /// The voxel the overlap is measured at, metres (the pair's base voxel).
    pub overlap_voxel_m: f32,
}

/// The fraction of `a`'s points within `radius_m` of a point of `b`, and of `b`'s within
/// `radius_m` of `a`, the smaller of the two: the overlap of [`Perturbation::Overlap`]. Both
/// clouds are voxelised at `voxel_m` first (so that density does not weigh), in one frame.
///
/// # Errors
/// If a cloud is empty or `voxel_m` / `radius_m` is not positive.
pub fn overlap_ratio(a: &PointCloud, b: &PointCloud, voxel_m: f32, radius_m: f32) -> Result<f64> {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(Error::InvalidInput { what: "overlap radius", reason: radius_m.to_string() });
    }
    let a = voxelize(a, voxel_m, VoxelMode::Mean)?.cloud;
    let b = voxelize(b, voxel_m, VoxelMode::Mean)?.cloud;
    let covered = |from: &PointCloud, to: &PointCloud| -> Result<f64> {
        let tree = KdTree3::new(to.positions())?;
        let r2 = radius_m * radius_m;
        let n = from.positions().iter().filter(|p| tree.nearest(p).distance_sq <= r2).count();
        Ok(n as f64 / from.len().max(1) as f64)
    };
    Ok(covered(&a, &b)?.min(covered(&b, &a)?))
}

/// The overlap radius for a voxel: 1.5 voxels (3.75 cm at 2.5 cm, Predator's 3DLoMatch rule).
pub fn overlap_radius_m(voxel_m: f32) -> f32 {
    1.5 * voxel_m
}

/// A seed for perturbation `index` of `pair`, from the run's `seed` (FNV-1a over the scene
/// and pair id, so that it does not depend on the order pairs are evaluated in).
fn pair_seed(seed: u64, pair: &EvalPair, index: usize) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
    for byte in pair.scene.bytes().chain([0]).chain(pair.pair_id.bytes()) {
        h ^= u64::from(byte);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
}

/// A uniformly random unit vector.
fn random_direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    random_rotation(rng) * Vector3::z()
}

/// `pair` with `perturbations` applied in order, each from its own seed (see the module
/// docs). Clouds are read as needed (a centroid, a distance percentile, an overlap).
///
/// # Errors
/// If a perturbation is invalid, a cloud cannot be read or becomes empty, or the pair's
/// overlap is already below an [`Perturbation::Overlap`] target.
pub fn perturb_pair(
    pair: &EvalPair,
    perturbations: &[Perturbation],
    config: &PerturbConfig,
) -> Result<EvalPair> {
    let mut out = pair.clone();
    for (index, perturbation) in perturbations.iter().enumerate() {
        perturbation.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(pair_seed(config.seed, pair, index));
        let edit_seed: u64 = rng.random();
        match *perturbation {
            Perturbation::RandomRotation => {
                let rotation = random_rotation(&mut rng);
                rotate_source(&mut out, rotation)?;
            }
            Perturbation::Rotation { angle_deg } => {
                let axis = Unit::new_normalize(random_direction(&mut rng));
                rotate_source(
                    &mut out,
                    UnitQuaternion::from_axis_angle(&axis, angle_deg.to_radians()),
                )?;
            }
            Perturbation::RandomThinning { keep } => {
                out.src.edits.push(PointEdit::Thin { keep, seed: edit_seed });
            }
            Perturbation::SensorBands { keep_one_of, band_m } => {
                let offset_m = rng.random::<f64>() * band_m * f64::from(keep_one_of);
                out.src.edits.push(PointEdit::Bands {
                    origin: Point3::origin(),
                    normal: None,
                    band_m,
                    keep_one_of,
                    offset_m,
                });
            }
            Perturbation::PlaneBands { keep_one_of, band_m } => {
                let origin = file_frame_cloud(&out.src)?.centroid().unwrap_or_else(Point3::origin);
                let normal = random_direction(&mut rng);
                let offset_m = rng.random::<f64>() * band_m * f64::from(keep_one_of);
                out.src.edits.push(PointEdit::Bands {
                    origin,
                    normal: Some(normal),
                    band_m,
                    keep_one_of,
                    offset_m,
                });
            }
            Perturbation::DistanceFalloff { exponent } => {
                let cloud = file_frame_cloud(&out.src)?;
                let mut d: Vec<f64> =
                    cloud.positions().iter().map(|p| p.cast::<f64>().coords.norm()).collect();
                d.sort_by(f64::total_cmp);
                let reference_m = d[d.len() / 20].max(f64::MIN_POSITIVE);
                out.src.edits.push(PointEdit::Falloff { reference_m, exponent, seed: edit_seed });
            }
            Perturbation::Noise { sigma_m } => {
                out.src.edits.push(PointEdit::Noise { sigma_m, seed: edit_seed });
            }
            Perturbation::Overlap { ratio } => {
                crop_to_overlap(&mut out, ratio, config.overlap_voxel_m, &mut rng)?;
            }
        }
    }
    Ok(out)
}

/// The fragment's points with its edits but without its `t_applied`: the frame edits live in.
fn file_frame_cloud(fragment: &crate::datasets::Fragment) -> Result<PointCloud> {
    let mut bare = fragment.clone();
    bare.t_applied = None;
    load_fragment(&bare)
}

/// Turns the source by `rotation` about its centroid (as the pair uses it), and the ground
/// truth with it.
fn rotate_source(pair: &mut EvalPair, rotation: UnitQuaternion<f64>) -> Result<()> {
    let centroid = load_fragment(&pair.src)?.centroid().ok_or(Error::InvalidInput {
        what: "perturbation",
        reason: "the source has no point".into(),
    })?;
    // p' = R (p − c) + c
    let turn = Translation3::from(centroid.coords)
        * Isometry3::from_parts(Translation3::identity(), rotation)
        * Translation3::from(-centroid.coords);
    pair.src.t_applied = Some(turn * pair.src.t_applied.unwrap_or_else(Isometry3::identity));
    pair.t_tgt_from_src *= turn.inverse();
    Ok(())
}

/// Crops both clouds by planes perpendicular to a random direction `u` in the target's
/// frame, the source keeping `u · x ≥ c − h` and the target `u · x ≤ c + h`, with `h` found
/// by bisection so that their [`overlap_ratio`] is `ratio` (within 0.01, or the closest
/// found in 40 steps).
fn crop_to_overlap(
    pair: &mut EvalPair,
    ratio: f64,
    voxel_m: f32,
    rng: &mut ChaCha8Rng,
) -> Result<()> {
    let radius_m = overlap_radius_m(voxel_m);
    let src = load_fragment(&pair.src)?.transformed(&pair.t_tgt_from_src);
    let tgt = load_fragment(&pair.tgt)?;
    let full = overlap_ratio(&src, &tgt, voxel_m, radius_m)?;
    if full < ratio {
        return Err(Error::InvalidInput {
            what: "overlap",
            reason: format!("the pair's overlap {full:.3} is already below the requested {ratio}"),
        });
    }
    let u = random_direction(rng);
    // The cut goes through the middle of the common part: the median of u·x over the
    // source points that have a target neighbour.
    let tree = KdTree3::new(tgt.positions())?;
    let mut common: Vec<f64> = src
        .positions()
        .iter()
        .filter(|p| tree.nearest(p).distance_sq <= radius_m * radius_m)
        .map(|p| u.dot(&p.cast::<f64>().coords))
        .collect();
    common.sort_by(f64::total_cmp);
    let c = common.get(common.len() / 2).copied().unwrap_or(0.0);
    let extent = |cloud: &PointCloud| {
        cloud
            .positions()
            .iter()
            .map(|p| (u.dot(&p.cast::<f64>().coords) - c).abs())
            .fold(0.0, f64::max)
    };
    let crop = |h: f64| -> Result<(PointCloud, PointCloud)> {
        let keep_src = PointEdit::HalfSpace { normal: u, offset_m: c - h };
        let keep_tgt = PointEdit::HalfSpace { normal: -u, offset_m: -(c + h) };
        Ok((keep_src.apply(&src)?, keep_tgt.apply(&tgt)?))
    };
    let (mut lo, mut hi) = (0.0, extent(&src).max(extent(&tgt)));
    let mut best = (f64::INFINITY, hi);
    for _ in 0..40 {
        let h = 0.5 * (lo + hi);
        let got = match crop(h) {
            Ok((s, t)) => overlap_ratio(&s, &t, voxel_m, radius_m)?,
            Err(_) => 0.0,
        };
        if (got - ratio).abs() < best.0 {
            best = ((got - ratio).abs(), h);
        }
        if (got - ratio).abs() <= 0.01 {
            break;
        }
        if got < ratio { lo = h } else { hi = h }
    }
    let h = best.1;
    // Both planes back into each file's frame: x_tgt = A p_file, so u·x ≥ o ⇔ (Rᵀu)·p ≥ o − u·t.
    let to_file = |a: Isometry3<f64>, normal: Vector3<f64>, offset_m: f64| {
        let n = a.rotation.inverse() * normal;
        PointEdit::HalfSpace { normal: n, offset_m: offset_m - normal.dot(&a.translation.vector) }
    };
    let src_in_tgt = pair.t_tgt_from_src * pair.src.t_applied.unwrap_or_else(Isometry3::identity);
    let tgt_in_tgt = pair.tgt.t_applied.unwrap_or_else(Isometry3::identity);
    pair.src.edits.push(to_file(src_in_tgt, u, c - h));
    pair.tgt.edits.push(to_file(tgt_in_tgt, -u, -(c + h)));
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use msreg_geometry::transform::rotation_error_deg;
    use msreg_io::write_ply;

    use super::*;
    use crate::datasets::{CloudSource, Fragment};

    /// A 3 m × 3 m × 1 m slab of points 2 cm apart, 1–4 m from the origin.
    fn slab() -> PointCloud {
        let mut points = Vec::new();
        for i in 0..150 {
            for j in 0..150 {
                for k in 0..3 {
                    let (x, y, z) = (i as f32 * 0.02, j as f32 * 0.02 - 1.5, 1.0 + k as f32 * 0.4);
                    points.push(Point3::new(x + 1.0, y, z));
                }
            }
        }
        PointCloud::new(points)
    }

    fn temp_file(name: &str, cloud: &PointCloud) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("msreg-perturb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        write_ply(&path, cloud).unwrap();
        path
    }

    fn fragment(path: &Path) -> Fragment {
        Fragment {
            id: "f".into(),
            source: CloudSource::File(path.to_path_buf()),
            t_applied: None,
            edits: Vec::new(),
            sensor_in_file: None,
        }
    }

    /// The source is the target file moved by a known motion: `t_tgt_from_src` is its inverse.
    fn moved_pair(name: &str) -> EvalPair {
        let cloud = slab();
        let motion = Isometry3::new(Vector3::new(0.3, -2.0, 0.5), Vector3::new(0.2, 0.4, -0.1));
        let src = temp_file(&format!("{name}-src.ply"), &cloud.transformed(&motion));
        let tgt = temp_file(&format!("{name}-tgt.ply"), &cloud);
        EvalPair {
            scene: "s".into(),
            pair_id: name.into(),
            src: fragment(&src),
            tgt: fragment(&tgt),
            t_tgt_from_src: motion.inverse(),
            information: None,
            consecutive: false,
        }
    }

    const CONFIG: PerturbConfig = PerturbConfig { seed: 7, overlap_voxel_m: 0.05 };

    /// Largest distance between the ground truth's image of each source point and the target
    /// point it came from (same index: the slab's points in file order).
    fn ground_truth_error(pair: &EvalPair) -> f64 {
        let src = load_fragment(&pair.src).unwrap();
        let tgt = load_fragment(&pair.tgt).unwrap();
        assert_eq!(src.len(), tgt.len());
        (0..src.len())
            .map(|i| (pair.t_tgt_from_src * src.position_f64(i) - tgt.position_f64(i)).norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn every_kind_parses_and_prints_back() {
        for spec in [
            "so3",
            "rotate:90",
            "thin:0.3",
            "bands:3:0.1",
            "plane-bands:2:0.2",
            "falloff:2",
            "noise:0.005",
            "overlap:0.2",
        ] {
            let p = Perturbation::parse(spec).unwrap();
            assert_eq!(p.to_string(), spec);
            assert_eq!(Perturbation::parse(&p.to_string()).unwrap(), p);
        }
        assert_eq!(
            Perturbation::parse("bands:4").unwrap(),
            Perturbation::SensorBands { keep_one_of: 4, band_m: DEFAULT_BAND_M }
        );
        for bad in [
            "",
            "spin",
            "so3:1",
            "rotate",
            "rotate:x",
            "rotate:190",
            "thin:0",
            "thin:1.5",
            "bands:0",
            "bands:2.5",
            "bands:2:-1",
            "falloff:0",
            "noise:-1",
            "overlap:1",
            "overlap:nan",
            "thin:0.5:1",
        ] {
            assert!(Perturbation::parse(bad).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn rotations_keep_the_ground_truth_exact_and_are_seeded() {
        let pair = moved_pair("rot");
        assert!(ground_truth_error(&pair) < 1e-5);
        let turned = perturb_pair(&pair, &[Perturbation::RandomRotation], &CONFIG).unwrap();
        let turn = turned.src.t_applied.unwrap();
        assert!(rotation_error_deg(&turn, &Isometry3::identity()) > 1.0, "it turned");
        // Exact up to the f32 of the points (the slab spans ~4 m).
        assert!(ground_truth_error(&turned) < 1e-5, "{}", ground_truth_error(&turned));
        // About the centroid: the centroid does not move.
        let before = load_fragment(&pair.src).unwrap().centroid().unwrap();
        let after = load_fragment(&turned.src).unwrap().centroid().unwrap();
        assert!((before - after).norm() < 1e-4);
        // Seeded: the same seed gives the same pair, another seed another rotation.
        assert_eq!(perturb_pair(&pair, &[Perturbation::RandomRotation], &CONFIG).unwrap(), turned);
        let other = PerturbConfig { seed: 8, ..CONFIG };
        let turned_8 = perturb_pair(&pair, &[Perturbation::RandomRotation], &other).unwrap();
        assert_ne!(turned_8.src.t_applied, turned.src.t_applied);

        for angle_deg in [0.0, 45.0, 180.0] {
            let p = perturb_pair(&pair, &[Perturbation::Rotation { angle_deg }], &CONFIG).unwrap();
            let got = rotation_error_deg(&p.src.t_applied.unwrap(), &Isometry3::identity());
            assert!((got - angle_deg).abs() < 1e-6, "{got} vs {angle_deg}");
            assert!(ground_truth_error(&p) < 1e-5);
        }
    }

    #[test]
    fn thinning_bands_and_falloff_keep_what_they_say() {
        let pair = moved_pair("density");
        let n = load_fragment(&pair.src).unwrap().len() as f64;
        let kept = |p: Perturbation| {
            let out = perturb_pair(&pair, &[p], &CONFIG).unwrap();
            assert_eq!(out.t_tgt_from_src, pair.t_tgt_from_src, "{p}: the ground truth moved");
            assert_eq!(out.tgt, pair.tgt, "{p}: the target changed");
            assert_eq!(out, perturb_pair(&pair, &[p], &CONFIG).unwrap(), "{p}: not seeded");
            (load_fragment(&out.src).unwrap(), out)
        };
        let (thin, _) = kept(Perturbation::RandomThinning { keep: 0.3 });
        assert!((thin.len() as f64 / n - 0.3).abs() < 0.01, "{}", thin.len() as f64 / n);

        for k in [2_u32, 3, 4] {
            for plane in [false, true] {
                let p = if plane {
                    Perturbation::PlaneBands { keep_one_of: k, band_m: 0.1 }
                } else {
                    Perturbation::SensorBands { keep_one_of: k, band_m: 0.1 }
                };
                let (cloud, out) = kept(p);
                let fraction = cloud.len() as f64 / n;
                assert!((fraction - 1.0 / f64::from(k)).abs() < 0.06, "{p}: kept {fraction}");
                // Every kept point lies in a kept band (measured in the file's frame).
                let PointEdit::Bands { origin, normal, band_m, keep_one_of, offset_m } =
                    out.src.edits[0].clone()
                else {
                    panic!("{p} made {:?}", out.src.edits);
                };
                assert!(cloud.positions().iter().all(|q| {
                    let q = q.cast::<f64>();
                    let d = normal.map_or((q - origin).norm(), |n| n.dot(&(q - origin)));
                    (((d - offset_m) / band_m).floor() as i64).rem_euclid(i64::from(keep_one_of))
                        == 0
                }));
            }
        }

        let (fall, out) = kept(Perturbation::DistanceFalloff { exponent: 2.0 });
        let PointEdit::Falloff { reference_m, .. } = out.src.edits[0] else { panic!() };
        let source = load_fragment(&pair.src).unwrap();
        let near = |c: &PointCloud| {
            c.positions().iter().filter(|p| f64::from(p.coords.norm()) <= reference_m).count()
        };
        assert_eq!(near(&fall), near(&source), "points nearer than d0 are all kept");
        assert!(fall.len() < source.len() * 3 / 4, "far points thinned");
    }

    #[test]
    fn noise_has_its_sigma_and_keeps_every_point() {
        let pair = moved_pair("noise");
        let out = perturb_pair(&pair, &[Perturbation::Noise { sigma_m: 0.01 }], &CONFIG).unwrap();
        let (a, b) = (load_fragment(&pair.src).unwrap(), load_fragment(&out.src).unwrap());
        assert_eq!(a.len(), b.len());
        let d: Vec<f64> = (0..a.len())
            .flat_map(|i| {
                let v = b.position_f64(i) - a.position_f64(i);
                [v.x, v.y, v.z]
            })
            .collect();
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        assert!((rms - 0.01).abs() < 5e-4, "rms {rms}");
        assert_eq!(out.t_tgt_from_src, pair.t_tgt_from_src);
    }

    #[test]
    fn overlap_crops_reach_the_target_and_keep_the_ground_truth() {
        let pair = moved_pair("overlap");
        for ratio in [0.1, 0.3, 0.6] {
            let p = Perturbation::Overlap { ratio };
            let out = perturb_pair(&pair, &[p, Perturbation::RandomRotation], &CONFIG).unwrap();
            let src = load_fragment(&out.src).unwrap().transformed(&out.t_tgt_from_src);
            let tgt = load_fragment(&out.tgt).unwrap();
            let got = overlap_ratio(&src, &tgt, 0.05, overlap_radius_m(0.05)).unwrap();
            assert!((got - ratio).abs() <= 0.02, "{ratio}: got {got}");
            assert!(src.len() < 67_500 && tgt.len() < 67_500, "both sides cropped");
        }
        // A pair cannot gain overlap by cropping.
        let far = EvalPair {
            t_tgt_from_src: Isometry3::translation(10.0, 0.0, 0.0) * pair.t_tgt_from_src,
            ..pair.clone()
        };
        let err = perturb_pair(&far, &[Perturbation::Overlap { ratio: 0.2 }], &CONFIG);
        assert!(err.unwrap_err().to_string().contains("already below"));
    }

    #[test]
    fn an_edit_that_empties_a_cloud_is_an_error() {
        let cloud = slab();
        let edit = PointEdit::HalfSpace { normal: Vector3::x(), offset_m: 100.0 };
        assert!(edit.apply(&cloud).is_err());
    }
}
