//! The robust estimator chosen at run time: one enum of names shared by every command
//! ([`EstimatorKind`]) and one dispatching adapter ([`AnyEstimator`]) whose defaults come
//! from the [`PipelineConfig`], so `register`, `eval` and `demo` cannot disagree on them.

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator};
use msreg_robust::{
    Fgr, FgrConfig, Mac, MacConfig, Ransac, RansacConfig, Sc2, Sc2Config, Teaser, TeaserConfig,
};

use crate::{PipelineConfig, Result};

/// The robust estimators the pipeline can be built with, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum EstimatorKind {
    /// Feature-matching RANSAC with edge-length and distance checks (Open3D's recipe).
    #[default]
    Ransac,
    /// TEASER: max clique, GNC-TLS rotation, adaptive-voting translation.
    Teaser,
    /// Fast Global Registration (Geman–McClure IRLS, TP3D's schedule).
    Fgr,
    /// SC²-PCR: seeds and consensus by second-order spatial compatibility (low overlap); the
    /// paper's 3DMatch lengths scaled by the base voxel / 0.025.
    Sc2,
    /// MAC: one hypothesis per maximal clique of the second-order compatibility graph (low
    /// overlap); the paper's 3DMatch lengths scaled by the base voxel / 0.025.
    Mac,
}

impl EstimatorKind {
    /// Every kind, in CLI order.
    pub const ALL: [Self; 5] = [Self::Ransac, Self::Teaser, Self::Fgr, Self::Sc2, Self::Mac];

    /// The CLI name (`ransac`, `teaser`, `fgr`, `sc2`, `mac`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Ransac => "ransac",
            Self::Teaser => "teaser",
            Self::Fgr => "fgr",
            Self::Sc2 => "sc2",
            Self::Mac => "mac",
        }
    }
}

impl std::fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = crate::Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<_> = Self::ALL.iter().map(|k| k.name()).collect();
            crate::Error::Config(format!("unknown estimator {s:?} (one of {})", names.join(", ")))
        })
    }
}

/// A robust estimator chosen at run time. All of ours report `msreg_robust::Error`, so one
/// enum dispatches without boxing.
#[derive(Debug, Clone)]
pub enum AnyEstimator {
    /// Feature-matching RANSAC.
    Ransac(Ransac),
    /// TEASER (max clique, GNC-TLS rotation, adaptive-voting translation).
    Teaser(Teaser),
    /// Fast Global Registration.
    Fgr(Fgr),
    /// SC²-PCR (second-order spatial compatibility), for low overlap.
    Sc2(Sc2),
    /// MAC (maximal cliques), for low overlap.
    Mac(Mac),
}

impl AnyEstimator {
    /// The estimator `kind` names with the defaults `config` derives from its base voxel:
    /// RANSAC and FGR with inliers within [`PipelineConfig::ransac_distance_m`], TEASER with
    /// the paper's settings and [`PipelineConfig::teaser_noise_bound_m`], SC²-PCR and MAC with
    /// their papers' lengths scaled to the base voxel.
    ///
    /// # Errors
    /// If a derived parameter is invalid (a non-positive base voxel).
    pub fn new(kind: EstimatorKind, config: &PipelineConfig) -> Result<Self> {
        config.check()?;
        Ok(match kind {
            EstimatorKind::Ransac => Self::Ransac(Ransac::new(ransac_config(config))?),
            EstimatorKind::Teaser => Self::Teaser(Teaser::new(teaser_config(config))?),
            EstimatorKind::Fgr => Self::Fgr(Fgr::new(FgrConfig {
                inlier_distance_m: config.ransac_distance_m(),
                ..FgrConfig::tp3d()
            })?),
            EstimatorKind::Sc2 => Self::Sc2(Sc2::new(sc2_config(config))?),
            EstimatorKind::Mac => Self::Mac(Mac::new(mac_config(config))?),
        })
    }

    /// As [`AnyEstimator::new`], with SC²-PCR's and MAC's defaults changed by `sc2` and `mac`
    /// (each used only by its own kind).
    ///
    /// # Errors
    /// If a derived or changed parameter is invalid.
    pub fn with_overrides(
        kind: EstimatorKind,
        config: &PipelineConfig,
        sc2: &Sc2Overrides,
        mac: &MacOverrides,
    ) -> Result<Self> {
        config.check()?;
        Ok(match kind {
            EstimatorKind::Sc2 => Self::Sc2(Sc2::new(sc2.apply(sc2_config(config)))?),
            EstimatorKind::Mac => Self::Mac(Mac::new(mac.apply(mac_config(config)))?),
            kind => Self::new(kind, config)?,
        })
    }

    /// Which kind this is.
    pub fn kind(&self) -> EstimatorKind {
        match self {
            Self::Ransac(_) => EstimatorKind::Ransac,
            Self::Teaser(_) => EstimatorKind::Teaser,
            Self::Fgr(_) => EstimatorKind::Fgr,
            Self::Sc2(_) => EstimatorKind::Sc2,
            Self::Mac(_) => EstimatorKind::Mac,
        }
    }
}

/// The pipeline's RANSAC: 1.5 FPFH voxels, the edge-length (0.9) and distance checks,
/// `config`'s iteration cap, confidence and seed.
pub fn ransac_config(config: &PipelineConfig) -> RansacConfig {
    let distance_m = config.ransac_distance_m();
    RansacConfig {
        edge_length_ratio: Some(0.9),
        distance_check_m: Some(distance_m),
        max_iterations: config.ransac_max_iterations,
        confidence: config.ransac_confidence,
        seed: config.seed,
        ..RansacConfig::open3d(distance_m)
    }
}

/// The pipeline's TEASER: the paper's evaluation settings (SPEC §4.2) with the noise bound
/// of [`PipelineConfig::teaser_noise_bound_m`]. Start from it to change one parameter.
pub fn teaser_config(config: &PipelineConfig) -> TeaserConfig {
    TeaserConfig {
        noise_bound_m: config.teaser_noise_bound_m(),
        polish: true,
        ..TeaserConfig::paper_3dmatch()
    }
}

/// The pipeline's SC²-PCR: the paper's 3DMatch lengths scaled by the base voxel / 0.025
/// ([`Sc2Config::scaled_to_voxel`]). Start from it to change one parameter.
pub fn sc2_config(config: &PipelineConfig) -> Sc2Config {
    Sc2Config::scaled_to_voxel(f64::from(config.base_voxel_m))
}

/// The pipeline's MAC: the paper's 3DMatch lengths scaled by the base voxel / 0.025
/// ([`MacConfig::scaled_to_voxel`]). Start from it to change one parameter.
pub fn mac_config(config: &PipelineConfig) -> MacConfig {
    MacConfig::scaled_to_voxel(f64::from(config.base_voxel_m))
}

/// Changes to [`sc2_config`]'s defaults, one per parameter (`None` keeps the default): what
/// `register --sc2-*` and `eval --sc2-*` give, applied at each pair's voxel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sc2Overrides {
    /// [`Sc2Config::compatibility_m`].
    pub compatibility_m: Option<f64>,
    /// [`Sc2Config::inlier_distance_m`].
    pub inlier_distance_m: Option<f64>,
    /// [`Sc2Config::seed_ratio`].
    pub seed_ratio: Option<f64>,
    /// [`Sc2Config::consensus_size`].
    pub consensus_size: Option<usize>,
    /// [`Sc2Config::nms_radius_m`].
    pub nms_radius_m: Option<f64>,
}

impl Sc2Overrides {
    /// `defaults` with the given parameters replaced.
    pub fn apply(&self, defaults: Sc2Config) -> Sc2Config {
        Sc2Config {
            compatibility_m: self.compatibility_m.unwrap_or(defaults.compatibility_m),
            inlier_distance_m: self.inlier_distance_m.unwrap_or(defaults.inlier_distance_m),
            seed_ratio: self.seed_ratio.unwrap_or(defaults.seed_ratio),
            consensus_size: self.consensus_size.unwrap_or(defaults.consensus_size),
            nms_radius_m: self.nms_radius_m.unwrap_or(defaults.nms_radius_m),
        }
    }

    /// Whether nothing is replaced.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// Changes to [`mac_config`]'s defaults, one per parameter (`None` keeps the default): what
/// `register --mac-*` and `eval --mac-*` give, applied at each pair's voxel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MacOverrides {
    /// [`MacConfig::compatibility_m`].
    pub compatibility_m: Option<f64>,
    /// [`MacConfig::inlier_distance_m`].
    pub inlier_distance_m: Option<f64>,
    /// [`MacConfig::max_graph_nodes`].
    pub max_graph_nodes: Option<usize>,
    /// [`MacConfig::max_search_words`].
    pub max_search_words: Option<usize>,
}

impl MacOverrides {
    /// `defaults` with the given parameters replaced.
    pub fn apply(&self, defaults: MacConfig) -> MacConfig {
        MacConfig {
            compatibility_m: self.compatibility_m.unwrap_or(defaults.compatibility_m),
            inlier_distance_m: self.inlier_distance_m.unwrap_or(defaults.inlier_distance_m),
            max_graph_nodes: self.max_graph_nodes.unwrap_or(defaults.max_graph_nodes),
            max_search_words: self.max_search_words.unwrap_or(defaults.max_search_words),
        }
    }

    /// Whether nothing is replaced.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

impl RobustEstimator for AnyEstimator {
    type Error = msreg_robust::Error;

    fn name(&self) -> &str {
        match self {
            Self::Ransac(e) => e.name(),
            Self::Teaser(e) => e.name(),
            Self::Fgr(e) => e.name(),
            Self::Sc2(e) => e.name(),
            Self::Mac(e) => e.name(),
        }
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate, Self::Error> {
        match self {
            Self::Ransac(e) => e.estimate(matches),
            Self::Teaser(e) => e.estimate(matches),
            Self::Fgr(e) => e.estimate(matches),
            Self::Sc2(e) => e.estimate(matches),
            Self::Mac(e) => e.estimate(matches),
        }
    }

    fn hypotheses(
        &self,
        matches: &MatchedPoints,
        max: usize,
    ) -> Result<Vec<Estimate>, Self::Error> {
        match self {
            Self::Ransac(e) => e.hypotheses(matches, max),
            Self::Teaser(e) => e.hypotheses(matches, max),
            Self::Fgr(e) => e.hypotheses(matches, max),
            Self::Sc2(e) => e.hypotheses(matches, max),
            Self::Mac(e) => e.hypotheses(matches, max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_errors() {
        for kind in EstimatorKind::ALL {
            assert_eq!(kind.name().parse::<EstimatorKind>().unwrap(), kind);
            let config = PipelineConfig::for_base_voxel(0.025, 0);
            assert_eq!(AnyEstimator::new(kind, &config).unwrap().kind(), kind);
        }
        let err = "magsac".parse::<EstimatorKind>().unwrap_err().to_string();
        assert!(err.contains("magsac") && err.contains("sc2, mac"), "{err}");
    }

    #[test]
    fn defaults_follow_the_base_voxel() {
        let config = PipelineConfig::for_base_voxel(0.05, 0);
        // TEASER's bound is the paper's 0.1 m at 2.5 cm, scaled: 0.2 m at 5 cm.
        assert!((teaser_config(&config).noise_bound_m - 0.2).abs() < 1e-6);
        // RANSAC: 1.5 FPFH voxels of 10 cm.
        assert!((ransac_config(&config).max_correspondence_distance_m - 0.15).abs() < 1e-6);
        let bad = PipelineConfig::for_base_voxel(0.0, 0);
        assert!(AnyEstimator::new(EstimatorKind::Teaser, &bad).is_err());
    }
}
