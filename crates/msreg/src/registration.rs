//! The one-call API: a [`Registration`] built once from a descriptor, an estimator, a
//! refiner and a voxel size, then run on any number of cloud pairs.

use std::sync::Arc;

use msreg_geometry::PointCloud;
use msreg_robust::{MacConfig, Sc2Config, TeaserConfig};
use nalgebra::Isometry3;

use crate::estimator::{mac_config, sc2_config, teaser_config};
use crate::pipeline::{Outcome, configured};
use crate::{
    AnyDescriptor, AnyEstimator, DescribeAt, DescriptorChoice, EstimatorKind, NormalsTowards,
    PipelineConfig, Result, auto_base_voxel_for_pair,
};

/// A change to TEASER's default settings at the chosen voxel.
type TeaserEdit = Arc<dyn Fn(TeaserConfig) -> TeaserConfig + Send + Sync>;
type Sc2Edit = Arc<dyn Fn(Sc2Config) -> Sc2Config + Send + Sync>;
type MacEdit = Arc<dyn Fn(MacConfig) -> MacConfig + Send + Sync>;

/// Builds a [`Registration`]; every setting has the pipeline's default
/// ([`PipelineConfig::for_base_voxel`]): FPFH, RANSAC, ICP on, the voxel chosen from the data.
#[derive(Clone, Default)]
pub struct RegistrationBuilder {
    descriptor: DescriptorChoice,
    estimator: EstimatorKind,
    voxel_m: Option<f32>,
    refine: Option<bool>,
    normals_towards: Option<NormalsTowards>,
    seed: u64,
    min_inliers: Option<usize>,
    max_match_points: Option<usize>,
    knn: Option<usize>,
    verify_hypotheses: Option<usize>,
    sensors_at_origin: bool,
    free_space_rule: Option<crate::free_space::FreeSpaceRule>,
    teaser: Option<TeaserEdit>,
    sc2: Option<Sc2Edit>,
    mac: Option<MacEdit>,
}

impl std::fmt::Debug for RegistrationBuilder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegistrationBuilder")
            .field("descriptor", &self.descriptor)
            .field("estimator", &self.estimator)
            .field("voxel_m", &self.voxel_m)
            .field("refine", &self.refine)
            .field("normals_towards", &self.normals_towards)
            .field("seed", &self.seed)
            .field("min_inliers", &self.min_inliers)
            .field("max_match_points", &self.max_match_points)
            .field("knn", &self.knn)
            .field("verify_hypotheses", &self.verify_hypotheses)
            .field("sensors_at_origin", &self.sensors_at_origin)
            .field("free_space_rule", &self.free_space_rule)
            .field("teaser", &self.teaser.as_ref().map(|_| "edited"))
            .field("sc2", &self.sc2.as_ref().map(|_| "edited"))
            .field("mac", &self.mac.as_ref().map(|_| "edited"))
            .finish()
    }
}

impl RegistrationBuilder {
    /// The descriptor (default FPFH).
    pub fn descriptor(mut self, descriptor: DescriptorChoice) -> Self {
        self.descriptor = descriptor;
        self
    }

    /// The robust estimator (default RANSAC).
    pub fn estimator(mut self, estimator: EstimatorKind) -> Self {
        self.estimator = estimator;
        self
    }

    /// The data's base resolution, metres (2.5 cm for 3DMatch, ~2 mm for the bunny); FPFH
    /// works at twice it, ICP at it. Default: the learned model's finest grid, or for FPFH
    /// one chosen from each pair ([`auto_base_voxel_for_pair`]).
    pub fn voxel_m(mut self, voxel_m: f32) -> Self {
        self.voxel_m = Some(voxel_m);
        self
    }

    /// Whether point-to-plane ICP refines the estimate (default on).
    pub fn refine(mut self, refine: bool) -> Self {
        self.refine = Some(refine);
        self
    }

    /// Which way normals point (default [`NormalsTowards::Consistent`]).
    pub fn normals_towards(mut self, towards: NormalsTowards) -> Self {
        self.normals_towards = Some(towards);
        self
    }

    /// Seed of every random choice (default 0): the same seed gives the same transform.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Fewest estimator inliers for a transform to count as found (default 3).
    pub fn min_inliers(mut self, min_inliers: usize) -> Self {
        self.min_inliers = Some(min_inliers);
        self
    }

    /// Match at most this many random points per cloud (default: all).
    pub fn max_match_points(mut self, max_points: usize) -> Self {
        self.max_match_points = Some(max_points);
        self
    }

    /// Match the `k` nearest descriptors both ways instead of the mutual test (low overlap).
    pub fn knn(mut self, k: usize) -> Self {
        self.knn = Some(k);
        self
    }

    /// Verifies the estimator's best `k` hypotheses on the dense clouds: with known sensors
    /// ([`RegistrationBuilder::sensors_at_origin`]) the best supported one that respects
    /// their free space wins, otherwise the highest ICP fitness
    /// ([`PipelineConfig::verify_hypotheses`]; needs refinement on).
    pub fn verify_hypotheses(mut self, k: usize) -> Self {
        self.verify_hypotheses = Some(k);
        self
    }

    /// Says both clouds are in their sensors' frames ([`PipelineConfig::sensors_at_origin`]):
    /// verification then weighs how many points each hypothesis puts where a sensor saw
    /// through (default: sensors unknown).
    pub fn sensors_at_origin(mut self, yes: bool) -> Self {
        self.sensors_at_origin = yes;
        self
    }

    /// How verification with known sensors weighs free space against support (default:
    /// [`crate::free_space::FreeSpaceConfig::default`]'s rule).
    pub fn free_space_rule(mut self, rule: crate::free_space::FreeSpaceRule) -> Self {
        self.free_space_rule = Some(rule);
        self
    }

    /// Edits TEASER's settings (used with [`EstimatorKind::Teaser`]): `edit` receives the
    /// defaults at the pair's voxel ([`crate::estimator::teaser_config`]) and returns the
    /// settings to run with.
    pub fn teaser(
        mut self,
        edit: impl Fn(TeaserConfig) -> TeaserConfig + Send + Sync + 'static,
    ) -> Self {
        self.teaser = Some(Arc::new(edit));
        self
    }

    /// Edits SC²-PCR's settings (used with [`EstimatorKind::Sc2`]): `edit` receives the
    /// defaults at the pair's voxel ([`crate::estimator::sc2_config`]) and returns the settings
    /// to run with.
    pub fn sc2(mut self, edit: impl Fn(Sc2Config) -> Sc2Config + Send + Sync + 'static) -> Self {
        self.sc2 = Some(Arc::new(edit));
        self
    }

    /// Edits MAC's settings (used with [`EstimatorKind::Mac`]): `edit` receives the defaults at
    /// the pair's voxel ([`crate::estimator::mac_config`]) and returns the settings to run with.
    pub fn mac(mut self, edit: impl Fn(MacConfig) -> MacConfig + Send + Sync + 'static) -> Self {
        self.mac = Some(Arc::new(edit));
        self
    }

    /// Checks the settings and loads the descriptor (a learned model is read here, once).
    ///
    /// # Errors
    /// [`crate::Error::Config`] for a non-positive voxel or zero `knn`; a model file that
    /// cannot be read.
    pub fn build(self) -> Result<Registration> {
        if let Some(v) = self.voxel_m {
            crate::error::check_positive_length("the voxel", v)?;
        }
        if self.knn == Some(0) {
            return Err(crate::Error::Config("knn must be at least 1".into()));
        }
        if self.verify_hypotheses == Some(0) {
            return Err(crate::Error::Config("verify at least 1 hypothesis".into()));
        }
        if self.verify_hypotheses.is_some() && self.refine == Some(false) {
            return Err(crate::Error::Config(
                "verifying hypotheses refines each of them: it needs refinement on".into(),
            ));
        }
        // The descriptor is loaded at a placeholder voxel and rescaled per pair.
        let probe = PipelineConfig::for_base_voxel(self.voxel_m.unwrap_or(0.025), self.seed);
        let descriptor = AnyDescriptor::new(&self.descriptor, &probe)?;
        Ok(Registration { settings: self, descriptor })
    }
}

/// A configured registration: `register(src, tgt)` runs prepare → describe → match →
/// estimate → refine on two raw clouds.
///
/// ```
/// use msreg::{EstimatorKind, Registration};
/// use msreg_geometry::synthetic::demo_pair;
///
/// let pair = demo_pair(7)?; // two overlapping scans of a synthetic room, with their pose
/// let registration = Registration::builder().voxel_m(0.05).estimator(EstimatorKind::Ransac).build()?;
/// let result = registration.register(&pair.src, &pair.tgt)?;
/// assert!(result.valid());
/// let error = result.t_tgt_from_src().inverse() * pair.t_tgt_from_src;
/// assert!(error.translation.vector.norm() < 0.1, "{error}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Registration {
    settings: RegistrationBuilder,
    descriptor: AnyDescriptor,
}

/// What [`Registration::register`] found, with the configuration it ran.
#[derive(Debug, Clone)]
pub struct Registered {
    /// Every stage's result and time.
    pub outcome: Outcome,
    /// The pipeline configuration of this pair (its base voxel included).
    pub config: PipelineConfig,
    /// Whether the base voxel was chosen from the data.
    pub voxel_from_data: bool,
}

impl Registered {
    /// The transform that maps source points onto the target.
    pub fn t_tgt_from_src(&self) -> Isometry3<f64> {
        self.outcome.t_tgt_from_src
    }

    /// Whether a transform was found (valid, with enough inliers).
    pub fn valid(&self) -> bool {
        self.outcome.valid
    }
}

impl Registration {
    /// A builder with every default.
    pub fn builder() -> RegistrationBuilder {
        RegistrationBuilder::default()
    }

    /// The descriptor, as loaded.
    pub fn descriptor(&self) -> &AnyDescriptor {
        &self.descriptor
    }

    /// The pipeline configuration for the pair `src`, `tgt`, and whether its voxel was
    /// chosen from them.
    ///
    /// # Errors
    /// If no voxel is given and none can be chosen (an empty or degenerate cloud).
    pub fn config_for(&self, src: &PointCloud, tgt: &PointCloud) -> Result<(PipelineConfig, bool)> {
        let s = &self.settings;
        let model_grid = self.descriptor.finest_grid_m().map(|g| g as f32);
        let (base_voxel_m, from_data) = match s.voxel_m.or(model_grid) {
            Some(v) => (v, false),
            None => {
                let v = auto_base_voxel_for_pair(src, tgt)?;
                tracing::info!(voxel_m = v, "no voxel given: chose a base voxel from the data");
                (v, true)
            }
        };
        let mut config = PipelineConfig::for_base_voxel(base_voxel_m, s.seed);
        if let Some(refine) = s.refine {
            config.refine = refine;
        }
        if let Some(towards) = s.normals_towards {
            config.normals_towards = towards;
        }
        if let Some(n) = s.min_inliers {
            config.min_inliers = n;
        }
        config.max_match_points = s.max_match_points;
        config.knn = s.knn;
        config.verify_hypotheses = s.verify_hypotheses;
        config.sensors_at_origin = s.sensors_at_origin;
        if let Some(rule) = s.free_space_rule {
            config.free_space.rule = rule;
        }
        if matches!(self.descriptor, AnyDescriptor::MsSvConv(..)) {
            config.describe_at = DescribeAt::BaseGrid;
        }
        Ok((config, from_data))
    }

    /// The estimator for `config`: the chosen kind with its defaults, TEASER, SC²-PCR or MAC
    /// edited as the builder says.
    ///
    /// # Errors
    /// If a derived or edited parameter is invalid.
    pub fn estimator_for(&self, config: &PipelineConfig) -> Result<AnyEstimator> {
        let s = &self.settings;
        match (s.estimator, &s.teaser, &s.sc2, &s.mac) {
            (EstimatorKind::Teaser, Some(edit), _, _) => {
                Ok(AnyEstimator::Teaser(msreg_robust::Teaser::new(edit(teaser_config(config)))?))
            }
            (EstimatorKind::Sc2, _, Some(edit), _) => {
                Ok(AnyEstimator::Sc2(msreg_robust::Sc2::new(edit(sc2_config(config)))?))
            }
            (EstimatorKind::Mac, _, _, Some(edit)) => {
                Ok(AnyEstimator::Mac(msreg_robust::Mac::new(edit(mac_config(config)))?))
            }
            (kind, ..) => AnyEstimator::new(kind, config),
        }
    }

    /// Registers `src` onto `tgt` (raw clouds, in any frame).
    ///
    /// # Errors
    /// On bad input (an empty cloud, too few matches for the estimator) or a stage's failure.
    /// An estimator that finds no transform is not an error: see [`Registered::valid`].
    pub fn register(&self, src: &PointCloud, tgt: &PointCloud) -> Result<Registered> {
        let (config, voxel_from_data) = self.config_for(src, tgt)?;
        // The learned descriptor keeps its own grids unless a voxel was given (rescaling them
        // to the f32 base voxel would move them by its rounding).
        let descriptor = match (&self.descriptor, self.settings.voxel_m) {
            (AnyDescriptor::MsSvConv(..), None) => self.descriptor.clone(),
            _ => self.descriptor.at_base_voxel(&config)?,
        };
        let pipeline = configured(&config, descriptor, self.estimator_for(&config)?)?;
        let outcome = pipeline.run(src, tgt, &config)?;
        Ok(Registered { outcome, config, voxel_from_data })
    }
}
