//! The results of an evaluation: one [`PairResult`] per registered pair (a JSON line on
//! disk), aggregated per scene ([`summary`]) and laid out like the paper's tables
//! ([`markdown`]).

pub mod markdown;
pub mod summary;

pub use markdown::render_markdown;
pub use summary::{FmrPoint, Row, Summary, SummaryConfig, summarize};

use crate::metrics::StageTimes;

/// Everything measured on one pair.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairResult {
    /// The scene (sequence) of the pair.
    pub scene: String,
    /// The pair's id in its scene.
    pub pair_id: String,
    /// Source fragment id.
    pub src: String,
    /// Target fragment id.
    pub tgt: String,
    /// Whether the fragments are consecutive (left out of the official recall).
    pub consecutive: bool,
    /// The base voxel the pair was processed at, metres (descriptors at twice it).
    pub voxel_m: f32,
    /// Points of the source cloud the descriptors were computed on.
    pub n_src: usize,
    /// Points of the target cloud the descriptors were computed on.
    pub n_tgt: usize,
    /// Mutual descriptor matches between the random subsets (FMR's matches).
    pub fmr_matches: usize,
    /// Of those, the ones within τ1 under the ground truth.
    pub fmr_inliers: usize,
    /// `fmr_inliers / fmr_matches` (0 without a match).
    pub inlier_ratio: f64,
    /// Putative correspondences given to the estimator.
    pub n_correspondences: usize,
    /// Of those, the ones closer than τ1 under the ground truth: the inliers an estimator
    /// could find. `None` in results written before it was recorded.
    #[serde(default)]
    pub n_correspondence_inliers: Option<usize>,
    /// Inliers the estimator kept.
    pub n_inliers: usize,
    /// Whether the estimator stood behind its transform.
    pub valid: bool,
    /// The estimate, 4×4 row-major (the identity where estimation failed).
    pub t_tgt_from_src: [[f64; 4]; 4],
    /// Relative rotation error, degrees.
    pub rre_deg: f64,
    /// Relative translation error, metres.
    pub rte_m: f64,
    /// RRE and RTE below the dataset's thresholds (and a valid estimate).
    pub success: bool,
    /// Fontana's scaled registration error on the sampled source points.
    pub sre: f64,
    /// `ξᵀΣξ / Σ[0,0]` of the official 3DMatch recall, for non-consecutive pairs with a
    /// gt.info record; success iff ≤ 0.2².
    pub rr_error: Option<f64>,
    /// Wall time per stage.
    pub times: StageTimes,
    /// Whether both fragments' descriptors came from the cache.
    pub cached_descriptors: bool,
    /// Whether a cloud of the pair is one the learned model trained on (its provenance):
    /// a transductive figure, not a held-out one. Absent in results written before the check.
    #[serde(default)]
    pub seen_in_training: bool,
    /// With `--verify`, each hypothesis that was refined, in the estimator's order, against
    /// the ground truth: what a verifier's choice can be studied by. Empty (absent from the
    /// JSON line) without `--verify`, or when no hypothesis counted as found.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub verified: Vec<VerifiedCandidate>,
}

/// One refined hypothesis of a verified registration, against the ground truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VerifiedCandidate {
    /// Inliers the estimator found for it.
    pub n_inliers: usize,
    /// Its refinement's fitness (fraction of source points with a target point within the
    /// refiner's correspondence distance).
    pub fitness: f64,
    /// Its refinement's RMS distance of those pairs, metres.
    pub inlier_rmse_m: f64,
    /// Relative rotation error of the refined transform, degrees.
    pub rre_deg: f64,
    /// Relative translation error of the refined transform, metres.
    pub rte_m: f64,
    /// Whether the refined transform meets the dataset's thresholds.
    pub success: bool,
    /// Putative correspondences closer than one base voxel under the refined transform.
    pub matches_within_voxel: usize,
    /// Putative correspondences closer than two base voxels under the refined transform.
    pub matches_within_2_voxels: usize,
    /// Whether the verifier chose it.
    pub chosen: bool,
    /// Base-grid points of either cloud, under the refined transform, on directions the
    /// other's sensor recorded ([`msreg::Candidate::free_space`]); absent where no sensor is
    /// known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_space_seen: Option<usize>,
    /// Of those, the points in the space that sensor saw through.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_free_space: Option<usize>,
}
