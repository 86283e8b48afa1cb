//! The pipeline's parameters, all derived from one base voxel size: the single source of
//! every default (normal orientation, FPFH grid and radii, RANSAC, TEASER's noise bound, ICP).

use msreg_geometry::normals::NormalOrientation;
use msreg_robust::IcpConfig;
use nalgebra::Point3;

use crate::Result;
use crate::free_space::FreeSpaceConfig;

/// Which way estimated normals point (PCA leaves the sign open, and FPFH depends on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum NormalsTowards {
    /// The origin of each cloud's own frame: the sensor position for scans stored in their
    /// sensor frame (depth fragments, range scans, LiDAR sweeps), the common case.
    Origin,
    /// Each cloud's centroid: for clouds stored in an arbitrary frame.
    Centroid,
    /// Propagated over each cloud's surface so that neighbours agree, each connected part
    /// facing the centroid on average: independent of the frame, as `Centroid`, without its
    /// flips on surfaces that run past the centroid. The default.
    #[default]
    Consistent,
}

impl NormalsTowards {
    /// The CLI name (`origin`, `centroid`, `consistent`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Origin => "origin",
            Self::Centroid => "centroid",
            Self::Consistent => "consistent",
        }
    }

    /// The normal estimator's orientation rule.
    pub fn orientation(self) -> NormalOrientation {
        match self {
            Self::Origin => NormalOrientation::TowardsViewpoint(Point3::origin()),
            Self::Centroid => NormalOrientation::TowardsCentroid,
            // 10 neighbours: a connected graph on a voxelised surface, cheap to span.
            Self::Consistent => NormalOrientation::Consistent { neighbors: 10 },
        }
    }
}

/// Which of the two prepared clouds the descriptor sees (and the matches live on).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DescribeAt {
    /// The FPFH grid (`fpfh_voxel_factor` base voxels): the classical recipe.
    FpfhGrid,
    /// The base grid: the learned descriptor, whose finest head is the base voxel (the
    /// reference feeds it clouds grid-sampled at `first_subsampling`).
    BaseGrid,
}

/// Parameters of the FPFH + RANSAC + ICP pipeline.
///
/// `base_voxel_m` is the data's base resolution (the learned descriptor's finest grid: 2.5 cm
/// for 3DMatch, about 2 mm for the bunny). FPFH works on a coarser grid, `fpfh_voxel_m =
/// fpfh_voxel_factor · base_voxel_m`, with Open3D's registration recipe around it: normals
/// from 2 FPFH voxels, features from 5, RANSAC inliers within 1.5.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// Base resolution, metres; ICP runs on the clouds voxelised at it.
    pub base_voxel_m: f32,
    /// FPFH grid as a multiple of the base voxel (2: FPFH at 5 cm for 3DMatch's 2.5 cm).
    pub fpfh_voxel_factor: f32,
    /// Normal orientation.
    pub normals_towards: NormalsTowards,
    /// Which cloud is described and matched.
    pub describe_at: DescribeAt,
    /// Normal radius, in FPFH voxels.
    pub normal_radius_voxels: f32,
    /// FPFH radius, in FPFH voxels.
    pub feature_radius_voxels: f32,
    /// RANSAC inlier distance, in FPFH voxels.
    pub ransac_distance_voxels: f32,
    /// RANSAC iteration cap.
    pub ransac_max_iterations: usize,
    /// RANSAC early-exit confidence.
    pub ransac_confidence: f64,
    /// Fewest estimator inliers for a transform to count as found; below it the outcome is
    /// invalid even if the estimator accepted it.
    pub min_inliers: usize,
    /// Random points per cloud given to the matcher (the paper's protocol uses 5000).
    pub max_match_points: Option<usize>,
    /// With [`DescribeAt::BaseGrid`], match only one described point per voxel of this many
    /// base voxels (`None`: every described point). The descriptor still sees the whole
    /// base-grid cloud; matching the ~4× fewer points of the FPFH grid costs what FPFH's
    /// matching costs (the base grid of a 3DMatch fragment matched whole took 2 s).
    pub match_voxel_factor: Option<f32>,
    /// Match the `k` nearest descriptors of every point both ways, the most confident
    /// [`crate::pipeline::KNN_MAX_CORRESPONDENCES`] kept (low overlap, issue #22), instead of
    /// the mutual test (`None`).
    pub knn: Option<usize>,
    /// Whether to run ICP after RANSAC.
    pub refine: bool,
    /// Verify this many of the estimator's hypotheses on the dense clouds: each is refined
    /// by ICP, and the sensors' free space decides where a viewpoint is known
    /// ([`crate::free_space`]), the highest fitness otherwise (`None`: the estimator's best,
    /// as it ranks them). Needs `refine`; only estimators that rank several hypotheses
    /// (SC²-PCR, MAC) offer more than one.
    pub verify_hypotheses: Option<usize>,
    /// Each cloud is in its sensor's frame (depth frames, fused fragments in their first
    /// camera's, range scans): [`crate::prepare`] then records the origin as its
    /// [`crate::Prepared::viewpoint`], and verification reads the sensors' free space.
    pub sensors_at_origin: bool,
    /// The free-space test of verification ([`crate::free_space`]).
    pub free_space: FreeSpaceConfig,
    /// ICP correspondence distance, in base voxels.
    pub icp_distance_voxels: f32,
    /// Seed of every random choice (matcher subsets, RANSAC samples).
    pub seed: u64,
}

impl PipelineConfig {
    /// Open3D's 3DMatch recipe scaled to `base_voxel_m`.
    pub fn for_base_voxel(base_voxel_m: f32, seed: u64) -> Self {
        Self {
            base_voxel_m,
            fpfh_voxel_factor: 2.0,
            normals_towards: NormalsTowards::Consistent,
            describe_at: DescribeAt::FpfhGrid,
            normal_radius_voxels: 2.0,
            feature_radius_voxels: 5.0,
            ransac_distance_voxels: 1.5,
            ransac_max_iterations: 100_000,
            ransac_confidence: 0.999,
            min_inliers: 3,
            max_match_points: None,
            match_voxel_factor: Some(2.0),
            knn: None,
            refine: true,
            verify_hypotheses: None,
            sensors_at_origin: false,
            free_space: FreeSpaceConfig::default(),
            icp_distance_voxels: 2.0,
            seed,
        }
    }

    /// Fails with [`crate::Error::Config`] unless the base voxel and FPFH factor are finite
    /// and positive.
    ///
    /// # Errors
    /// As above.
    pub fn check(&self) -> Result<()> {
        crate::error::check_positive_length("the base voxel", self.base_voxel_m)?;
        crate::error::check_positive_length("the FPFH grid", self.fpfh_voxel_m())
    }

    /// RANSAC's (and FGR's) inlier distance, metres: `ransac_distance_voxels` FPFH voxels.
    pub fn ransac_distance_m(&self) -> f64 {
        f64::from(self.ransac_distance_voxels * self.fpfh_voxel_m())
    }

    /// The refiner's settings: point-to-plane ICP with correspondences within
    /// `icp_distance_voxels` base voxels.
    pub fn icp_config(&self) -> IcpConfig {
        IcpConfig::point_to_plane(f64::from(self.icp_distance_voxels * self.base_voxel_m))
    }

    /// The FPFH grid, metres.
    pub fn fpfh_voxel_m(&self) -> f32 {
        self.base_voxel_m * self.fpfh_voxel_factor
    }

    /// The inlier distance of the paper's inlier ratio: 0.1 m at 3DMatch's 2.5 cm base voxel,
    /// scaled with the base voxel for other data.
    pub fn inlier_distance_m(&self) -> f64 {
        self.scaled_from_3dmatch_m(0.1)
    }

    /// TEASER's noise bound in the paper's protocol: also 0.1 m at 2.5 cm, scaled the same way.
    pub fn teaser_noise_bound_m(&self) -> f64 {
        self.scaled_from_3dmatch_m(0.1)
    }

    /// A length given for 3DMatch's 2.5 cm base voxel, scaled to this base voxel.
    fn scaled_from_3dmatch_m(&self, at_3dmatch_m: f64) -> f64 {
        at_3dmatch_m * f64::from(self.base_voxel_m) / 0.025
    }
}
