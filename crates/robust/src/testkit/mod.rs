//! Seeded synthetic registration problems, shared by this crate's tests and (behind the
//! `testkit` feature) by conformance suites of other crates.
//!
//! Everything here is deterministic in its seed, so a failing case can be replayed exactly.
//! [`conformance`] is the suite every estimator passes, ours and other crates'.

#![allow(
    clippy::print_stdout,
    clippy::panic,
    reason = "test support: a property that fails panics, and the outlier sweep prints its row"
)]

pub mod conformance;

use msreg_geometry::{MatchedPoints, PointCloud};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};

/// A standard normal sample (Box–Muller), so the kit needs no distribution crate.
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // `1 − u` lies in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A rigid motion with a rotation drawn uniformly from SO(3) (a normalised 4-D Gaussian
/// quaternion) and a translation uniform in `[−max_translation_m, max_translation_m]³`.
pub fn random_isometry<R: Rng + ?Sized>(rng: &mut R, max_translation_m: f64) -> Isometry3<f64> {
    let q = Quaternion::new(
        standard_normal(rng),
        standard_normal(rng),
        standard_normal(rng),
        standard_normal(rng),
    );
    let translation = Vector3::from_fn(|_, _| {
        if max_translation_m > 0.0 {
            rng.random_range(-max_translation_m..=max_translation_m)
        } else {
            0.0
        }
    });
    Isometry3::from_parts(Translation3::from(translation), UnitQuaternion::from_quaternion(q))
}

/// How to generate a [`SyntheticMatches`] problem.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticMatchesConfig {
    /// Number of correspondences.
    pub correspondences: usize,
    /// Fraction of correspondences that are outliers, in `[0, 1]`.
    pub outlier_ratio: f64,
    /// Standard deviation of the isotropic Gaussian noise added to each inlier's target point,
    /// metres (per axis).
    pub noise_sigma_m: f64,
    /// Side of the cube, centred on the origin, in which source points are drawn, metres.
    pub cube_side_m: f64,
    /// Bound of each translation component of the random motion, metres.
    pub max_translation_m: f64,
    /// Seed of every random draw.
    pub seed: u64,
}

impl SyntheticMatchesConfig {
    /// Points in a 3 m cube, σ = 1 cm noise, a uniformly random rotation and a translation of
    /// up to 1 m per axis.
    pub fn cube(correspondences: usize, outlier_ratio: f64, seed: u64) -> Self {
        Self {
            correspondences,
            outlier_ratio,
            noise_sigma_m: 0.01,
            cube_side_m: 3.0,
            max_translation_m: 1.0,
            seed,
        }
    }
}

/// A synthetic correspondence problem with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticMatches {
    /// The putative matches.
    pub matches: MatchedPoints,
    /// The motion the inliers follow.
    pub t_tgt_from_src: Isometry3<f64>,
    /// Indices of the true inliers, ascending.
    pub inliers: Vec<u32>,
}

/// Draws a problem: source points uniform in the cube; an inlier's target is the moved source
/// point plus noise; an outlier's target is an independent uniform point of the moved cube, so
/// outliers cover the same region as inliers.
///
/// # Errors
/// [`Error::InvalidConfig`] if the outlier ratio is outside `[0, 1]`, a length is negative or
/// not finite, or there are more than `u32::MAX` correspondences.
pub fn synthetic_matches(config: &SyntheticMatchesConfig) -> Result<SyntheticMatches> {
    let invalid = |name: &'static str, value: f64, reason: &'static str| Error::InvalidConfig {
        name,
        value: value.to_string(),
        reason,
    };
    if !(0.0..=1.0).contains(&config.outlier_ratio) {
        return Err(invalid(
            "SyntheticMatchesConfig::outlier_ratio",
            config.outlier_ratio,
            "must be in [0, 1]",
        ));
    }
    for (name, value) in [
        ("SyntheticMatchesConfig::noise_sigma_m", config.noise_sigma_m),
        ("SyntheticMatchesConfig::cube_side_m", config.cube_side_m),
        ("SyntheticMatchesConfig::max_translation_m", config.max_translation_m),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(invalid(name, value, "must be finite and non-negative"));
        }
    }
    let n = config.correspondences;
    if u32::try_from(n).is_err() {
        return Err(invalid(
            "SyntheticMatchesConfig::correspondences",
            n as f64,
            "at most u32::MAX",
        ));
    }

    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let truth = random_isometry(&mut rng, config.max_translation_m);
    let half = config.cube_side_m / 2.0;
    let in_cube = |rng: &mut ChaCha8Rng| {
        Point3::from(Vector3::from_fn(|_, _| {
            if half > 0.0 { rng.random_range(-half..=half) } else { 0.0 }
        }))
    };
    let outliers = (config.outlier_ratio * n as f64).round() as usize;
    let mut is_outlier = vec![false; n];
    for k in rand::seq::index::sample(&mut rng, n, outliers.min(n)) {
        is_outlier[k] = true;
    }
    let mut src = Vec::with_capacity(n);
    let mut tgt = Vec::with_capacity(n);
    let mut inliers = Vec::with_capacity(n - outliers.min(n));
    for (k, &outlier) in is_outlier.iter().enumerate() {
        let s = in_cube(&mut rng);
        let t = if outlier {
            truth * in_cube(&mut rng)
        } else {
            inliers.push(k as u32);
            let noise = Vector3::from_fn(|_, _| standard_normal(&mut rng) * config.noise_sigma_m);
            truth * s + noise
        };
        src.push(s);
        tgt.push(t);
    }
    Ok(SyntheticMatches { matches: MatchedPoints::new(src, tgt)?, t_tgt_from_src: truth, inliers })
}

/// The height field `z = amplitude_m · sin(3x) · cos(2y)` sampled on a square grid of
/// `[−half_extent_m, half_extent_m]²` with step `spacing_m`, with its analytic unit normals: a
/// smooth surface that constrains all six degrees of freedom, for ICP tests.
///
/// # Errors
/// [`Error::InvalidConfig`] if `spacing_m` is not positive and finite, or `half_extent_m` is
/// negative or not finite.
pub fn height_field(half_extent_m: f64, spacing_m: f64, amplitude_m: f64) -> Result<PointCloud> {
    if !(spacing_m.is_finite() && spacing_m > 0.0) {
        return Err(Error::InvalidConfig {
            name: "height_field::spacing_m",
            value: spacing_m.to_string(),
            reason: "must be positive and finite",
        });
    }
    if !(half_extent_m.is_finite() && half_extent_m >= 0.0) {
        return Err(Error::InvalidConfig {
            name: "height_field::half_extent_m",
            value: half_extent_m.to_string(),
            reason: "must be finite and non-negative",
        });
    }
    let steps = (2.0 * half_extent_m / spacing_m).floor() as usize + 1;
    let mut positions = Vec::with_capacity(steps * steps);
    let mut normals = Vec::with_capacity(steps * steps);
    for i in 0..steps {
        for j in 0..steps {
            let x = -half_extent_m + i as f64 * spacing_m;
            let y = -half_extent_m + j as f64 * spacing_m;
            let z = amplitude_m * (3.0 * x).sin() * (2.0 * y).cos();
            let dz_dx = amplitude_m * 3.0 * (3.0 * x).cos() * (2.0 * y).cos();
            let dz_dy = -amplitude_m * 2.0 * (3.0 * x).sin() * (2.0 * y).sin();
            positions.push(Point3::new(x, y, z).cast::<f32>());
            normals.push(Vector3::new(-dz_dx, -dz_dy, 1.0).normalize().cast::<f32>());
        }
    }
    Ok(PointCloud::new(positions).with_normals(normals)?)
}
