//! UDGE configurations: the TOML schema, the presets for 3DMatch, ETH, TUM and ModelNet
//! (`configs/udge/*.toml`, the values of ../shared/SPEC.md §3.1), and their validation.
//!
//! A configuration names every parameter: there is no `Default`. Start from a preset
//! ([`UdgeConfig::preset`]) or a TOML file ([`UdgeConfig::load`]) and change fields.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result, invalid};
use crate::param::{Scalar, ValidRange, check};
use crate::transforms::{
    Compose, CropCenter, CubeCrop, EllipsoidCrop, FixedPoints, FixedSphereDropout, GridMode,
    GridSampling, Identity, Lottery, PeriodicSampling, Random3AxisRotation, RandomNoise,
    RandomScaleAnisotropic, SphereCrop, Transform, VirtualView,
};

/// Most attempts a configuration may ask for: bounds the work of one pair when a scan
/// cannot give `min_points` pairs.
pub const MAX_ATTEMPTS_LIMIT: usize = 10_000;

/// The shipped presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// Self-supervised 3DMatch (`fragment3dmatch_sparse_ss`): indoor RGB-D fragments.
    ThreeDMatch,
    /// ETH / PCRB (`eth_base`): outdoor terrestrial laser scans.
    Eth,
    /// TUM / PCRB (`testtum_ss`): indoor Kinect frames.
    Tum,
    /// ModelNet pre-training (`modelnet_sparse_ss`): shapes in the unit sphere.
    ModelNet,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Self; 4] = [Self::ThreeDMatch, Self::Eth, Self::Tum, Self::ModelNet];

    /// The name used on the command line and as the TOML file stem.
    pub fn name(self) -> &'static str {
        match self {
            Self::ThreeDMatch => "3dmatch",
            Self::Eth => "eth",
            Self::Tum => "tum",
            Self::ModelNet => "modelnet",
        }
    }

    /// The preset called `name` (as [`Preset::name`] spells it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The TOML text of the preset (the committed `configs/udge/<name>.toml`).
    pub fn toml(self) -> &'static str {
        match self {
            Self::ThreeDMatch => include_str!("../../../configs/udge/3dmatch.toml"),
            Self::Eth => include_str!("../../../configs/udge/eth.toml"),
            Self::Tum => include_str!("../../../configs/udge/tum.toml"),
            Self::ModelNet => include_str!("../../../configs/udge/modelnet.toml"),
        }
    }
}

/// A complete UDGE configuration (../shared/SPEC.md §3.1–§3.4).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UdgeConfig {
    /// A name for reports.
    pub name: String,
    /// Applied once to every scan before pairs are made (`pre_transform`, grid 0.02 mean).
    pub pre_grid: Option<GridSpec>,
    /// The self-supervised crop (`ss_transform`), drawn independently for source and target.
    pub crop: TransformSpec,
    /// How positives are found and how often to retry.
    pub pairs: PairConfig,
    /// The train transform, applied independently to source and target after the pairs are
    /// found (order matters).
    pub augment: Vec<TransformSpec>,
}

/// A voxel grid.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Voxel side, metres.
    pub voxel_m: f32,
    /// What a voxel keeps.
    pub mode: GridMode,
}

/// How a point of the source ball finds its positive in the target (../shared/SPEC.md §3.2
/// step 2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositiveRule {
    /// The reference: a uniformly random target point within `max_dist_overlap_m`, the pair
    /// dropped when that point coincides with the source point (distance 0).
    RandomNeighbour,
    /// The nearest target point within `max_dist_overlap_m`, the identical point included.
    Nearest,
}

/// Pair synthesis parameters.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairConfig {
    /// Radius of the source ball the positives come from, metres (`min/max_size_block`).
    pub block_radius_m: Scalar,
    /// Largest source–target distance of a positive, metres (`max_dist_overlap`, 0.05).
    pub max_dist_overlap_m: f32,
    /// Crops are redrawn until at least this many positives are found (`min_points`).
    pub min_points: usize,
    /// The positive rule.
    pub rule: PositiveRule,
    /// Positives kept per pair after augmentation (`num_pos_pairs`, 30 000).
    pub max_pairs: usize,
    /// Attempts (crop draws) before giving up with [`Error::TooFewPairs`]; at most
    /// [`MAX_ATTEMPTS_LIMIT`]. The reference loops forever.
    pub max_attempts: usize,
}

/// One transform of a pipeline, as written in TOML (`kind = "cube_crop"`, …).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TransformSpec {
    /// No change.
    Identity,
    /// `steps` in order.
    Compose {
        /// The steps, first applied first.
        steps: Vec<TransformSpec>,
    },
    /// One of `options`, chosen uniformly on every call.
    Lottery {
        /// The options.
        options: Vec<TransformSpec>,
    },
    /// [`CubeCrop`].
    CubeCrop {
        /// Half the cube side, metres.
        half_size_m: Scalar,
        /// Grid of the centre draw, metres.
        center_grid_m: f32,
        /// Orientation range per axis, degrees.
        max_angle_deg: [f64; 3],
    },
    /// [`SphereCrop`].
    SphereCrop {
        /// Ball radius, metres.
        radius_m: Scalar,
        /// Grid of the centre draw, metres.
        center_grid_m: f32,
    },
    /// [`EllipsoidCrop`].
    EllipsoidCrop {
        /// Semi-axes, metres.
        radii_m: [Scalar; 3],
        /// Grid of the centre draw, metres.
        center_grid_m: f32,
        /// Orientation range per axis, degrees.
        max_angle_deg: [f64; 3],
    },
    /// [`FixedSphereDropout`].
    FixedSphereDropout {
        /// Dropout radius, metres.
        radius_m: Scalar,
    },
    /// [`PeriodicSampling`].
    PeriodicSampling {
        /// Period `T`, metres.
        period_m: Scalar,
        /// Kept proportion `ρ`.
        prop: Scalar,
        /// Box multiplier `b`.
        box_multiplier: Scalar,
    },
    /// [`FixedPoints`].
    FixedPoints {
        /// Points drawn with replacement.
        n: usize,
    },
    /// [`RandomNoise`].
    RandomNoise {
        /// Standard deviation, metres.
        sigma_m: f64,
        /// Clip per coordinate, metres.
        clip_m: f64,
    },
    /// [`Random3AxisRotation`].
    RandomRotation {
        /// Range per axis, degrees.
        max_angle_deg: [f64; 3],
    },
    /// [`RandomScaleAnisotropic`].
    RandomScaleAnisotropic {
        /// Smallest factor.
        min: f64,
        /// Largest factor.
        max: f64,
    },
    /// [`VirtualView`].
    VirtualView {
        /// Direction from the cloud to its original scanner, in the cloud's frame.
        toward_sensor: [f64; 3],
        /// Turn range of the view per axis, degrees.
        max_turn_deg: [f64; 3],
        /// The new view's sample spacing, metres.
        pixel_m: Scalar,
    },
    /// [`GridSampling`].
    GridSampling {
        /// Voxel side, metres.
        voxel_m: f32,
        /// What a voxel keeps.
        mode: GridMode,
    },
}

impl TransformSpec {
    /// Builds the transform; `path` names it in errors (`crop.options[1]`).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an out-of-range parameter, with its path.
    pub fn build(&self, path: &str) -> Result<Box<dyn Transform>> {
        self.build_inner(path).map_err(|e| match e {
            Error::InvalidConfig { field, value, reason } if !field.starts_with(path) => {
                Error::InvalidConfig { field: format!("{path}.{field}"), value, reason }
            }
            other => other,
        })
    }

    fn build_inner(&self, path: &str) -> Result<Box<dyn Transform>> {
        let list = |items: &[TransformSpec], name: &str| -> Result<Vec<Box<dyn Transform>>> {
            items.iter().enumerate().map(|(i, s)| s.build(&format!("{path}.{name}[{i}]"))).collect()
        };
        Ok(match self {
            Self::Identity => Box::new(Identity),
            Self::Compose { steps } => Box::new(Compose::new(list(steps, "steps")?)),
            Self::Lottery { options } => Box::new(Lottery::new(list(options, "options")?)?),
            Self::CubeCrop { half_size_m, center_grid_m, max_angle_deg } => Box::new(
                CubeCrop::new(*half_size_m, CropCenter::new(*center_grid_m)?, *max_angle_deg)?,
            ),
            Self::SphereCrop { radius_m, center_grid_m } => {
                Box::new(SphereCrop::new(*radius_m, CropCenter::new(*center_grid_m)?)?)
            }
            Self::EllipsoidCrop { radii_m, center_grid_m, max_angle_deg } => Box::new(
                EllipsoidCrop::new(*radii_m, CropCenter::new(*center_grid_m)?, *max_angle_deg)?,
            ),
            Self::FixedSphereDropout { radius_m } => Box::new(FixedSphereDropout::new(*radius_m)?),
            Self::PeriodicSampling { period_m, prop, box_multiplier } => {
                Box::new(PeriodicSampling::new(*period_m, *prop, *box_multiplier)?)
            }
            Self::FixedPoints { n } => Box::new(FixedPoints::new(*n)?),
            Self::RandomNoise { sigma_m, clip_m } => Box::new(RandomNoise::new(*sigma_m, *clip_m)?),
            Self::RandomRotation { max_angle_deg } => {
                Box::new(Random3AxisRotation::new(*max_angle_deg)?)
            }
            Self::RandomScaleAnisotropic { min, max } => {
                Box::new(RandomScaleAnisotropic::new(*min, *max)?)
            }
            Self::VirtualView { toward_sensor, max_turn_deg, pixel_m } => {
                Box::new(VirtualView::new(*toward_sensor, *max_turn_deg, *pixel_m)?)
            }
            Self::GridSampling { voxel_m, mode } => Box::new(GridSampling::new(*voxel_m, *mode)?),
        })
    }

    /// The largest distance the transform can move a point away from where its geometric
    /// map ([`crate::tracked::TrackedCloud::t_cloud_from_base`]) sends it, metres, measured
    /// before any later scaling: noise (`√3 · clip`) and mean-mode grids (a voxel diagonal).
    pub fn max_displacement_m(&self) -> f64 {
        match self {
            Self::Compose { steps } => steps.iter().map(Self::max_displacement_m).sum(),
            Self::Lottery { options } => {
                options.iter().map(Self::max_displacement_m).fold(0.0, f64::max)
            }
            Self::RandomNoise { clip_m, .. } => 3f64.sqrt() * clip_m,
            Self::GridSampling { voxel_m, mode: GridMode::Mean } => {
                3f64.sqrt() * f64::from(*voxel_m)
            }
            _ => 0.0,
        }
    }
}

impl UdgeConfig {
    /// A shipped preset.
    ///
    /// # Errors
    /// Never for the committed files (a test loads each); the signature allows a
    /// hand-edited build.
    pub fn preset(preset: Preset) -> Result<Self> {
        Self::from_toml(preset.toml(), preset.name())
    }

    /// Parses and validates TOML text; `name` is used in errors.
    ///
    /// # Errors
    /// [`Error::ConfigParse`] for invalid TOML or unknown / missing fields,
    /// [`Error::InvalidConfig`] for an out-of-range value.
    pub fn from_toml(text: &str, name: &str) -> Result<Self> {
        let config: Self = toml::from_str(text)
            .map_err(|e| Error::ConfigParse { name: name.to_owned(), message: e.to_string() })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    ///
    /// # Errors
    /// [`Error::Io`] if it cannot be read, then as [`UdgeConfig::from_toml`].
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Checks every value (building the transforms once).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        self.build().map(|_| ())
    }

    /// The validated, built pipeline: pre-grid, crop and augmentation.
    pub(crate) fn build(&self) -> Result<BuiltPipeline> {
        if self.name.trim().is_empty() {
            return Err(invalid("name", "\"\"", "must not be empty"));
        }
        let pre_grid = self
            .pre_grid
            .map(|g| GridSampling::new(g.voxel_m, g.mode))
            .transpose()
            .map_err(|e| prefix(e, "pre_grid"))?;
        let p = &self.pairs;
        p.block_radius_m.validate("pairs.block_radius_m", ValidRange::POSITIVE)?;
        check("pairs.max_dist_overlap_m", f64::from(p.max_dist_overlap_m), ValidRange::POSITIVE)?;
        if p.min_points == 0 {
            return Err(invalid("pairs.min_points", 0, "must be at least 1"));
        }
        if p.max_pairs == 0 {
            return Err(invalid("pairs.max_pairs", 0, "must be at least 1"));
        }
        if !(1..=MAX_ATTEMPTS_LIMIT).contains(&p.max_attempts) {
            return Err(invalid("pairs.max_attempts", p.max_attempts, "must be in 1..=10000"));
        }
        let crop = self.crop.build("crop")?;
        let augment = self
            .augment
            .iter()
            .enumerate()
            .map(|(i, s)| s.build(&format!("augment[{i}]")))
            .collect::<Result<Vec<_>>>()?;
        Ok(BuiltPipeline { pre_grid, crop, augment: Compose::new(augment) })
    }

    /// The largest displacement the augmentation can add to a point (noise), metres, in
    /// the frame before its rotation and scale ([`TransformSpec::max_displacement_m`]).
    pub fn max_augment_displacement_m(&self) -> f64 {
        self.augment.iter().map(TransformSpec::max_displacement_m).sum()
    }
}

fn prefix(e: Error, path: &str) -> Error {
    match e {
        Error::InvalidConfig { field, value, reason } => {
            Error::InvalidConfig { field: format!("{path}.{field}"), value, reason }
        }
        other => other,
    }
}

/// A configuration turned into transforms.
#[derive(Debug)]
pub(crate) struct BuiltPipeline {
    pub(crate) pre_grid: Option<GridSampling>,
    pub(crate) crop: Box<dyn Transform>,
    pub(crate) augment: Compose,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_loads_with_the_spec_values() {
        for p in Preset::ALL {
            let c = UdgeConfig::preset(p).unwrap();
            assert_eq!(Preset::from_name(p.name()), Some(p));
            assert_eq!(c.pairs.max_pairs, 30_000, "{}", p.name());
            assert!((c.pairs.max_dist_overlap_m - 0.05).abs() < 1e-9);
            assert_eq!(c.pre_grid, Some(GridSpec { voxel_m: 0.02, mode: GridMode::Mean }));
            assert_eq!(c.pairs.rule, PositiveRule::RandomNeighbour);
        }
        let min_points = |p| UdgeConfig::preset(p).unwrap().pairs.min_points;
        assert_eq!(min_points(Preset::Eth), 5000);
        assert_eq!(min_points(Preset::Tum), 300);
        assert_eq!(min_points(Preset::ModelNet), 500);
        assert_eq!(min_points(Preset::ThreeDMatch), 1000);
        let eth = UdgeConfig::preset(Preset::Eth).unwrap();
        assert_eq!(eth.pairs.block_radius_m, Scalar::uniform(5.0, 7.0));
        assert!(matches!(eth.augment.first(), Some(TransformSpec::FixedPoints { n: 20_000 })));
        assert!(matches!(
            eth.augment.last(),
            Some(TransformSpec::GridSampling { mode: GridMode::Last, .. })
        ));
        let tum = UdgeConfig::preset(Preset::Tum).unwrap();
        assert!(!tum.augment.iter().any(|s| matches!(s, TransformSpec::FixedPoints { .. })));
        assert!((tum.max_augment_displacement_m() - 3f64.sqrt() * 0.03).abs() < 1e-12);
    }

    #[test]
    fn bad_values_give_errors_naming_the_field() {
        let base = Preset::Eth.toml();
        let cases = [
            ("min_points = 5000", "min_points = 0", "pairs.min_points"),
            ("max_attempts = 50", "max_attempts = 100000", "pairs.max_attempts"),
            ("max_dist_overlap_m = 0.05", "max_dist_overlap_m = -0.05", "pairs.max_dist_overlap_m"),
            (
                "half_size_m = 5.0",
                "half_size_m = -5.0",
                "crop.options[0].steps[1].cube_crop.half_size_m",
            ),
            ("n = 20000", "n = 0", "augment[0].fixed_points.n"),
        ];
        for (from, to, field) in cases {
            assert!(base.contains(from), "{from}");
            let err = UdgeConfig::from_toml(&base.replacen(from, to, 1), "t").unwrap_err();
            assert!(matches!(&err, Error::InvalidConfig { field: f, .. } if f == field), "{err}");
        }
        let unknown = base.replacen("min_points = 5000", "min_points = 5000\nmin_pionts = 3", 1);
        let err = UdgeConfig::from_toml(&unknown, "t").unwrap_err();
        assert!(
            matches!(err, Error::ConfigParse { .. }) && err.to_string().contains("min_pionts"),
            "{err}"
        );
        assert!(UdgeConfig::from_toml("name = 3", "t").is_err());
        assert!(UdgeConfig::load(Path::new("/nonexistent.toml")).is_err());
    }
}
