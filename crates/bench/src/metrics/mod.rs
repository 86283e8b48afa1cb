//! The evaluation metrics of the paper's protocols (../shared/SPEC.md §4.1 steps 2–9), one
//! module per metric:
//!
//! - [`fmr`]: inlier ratio of mutual descriptor matches per pair and feature-match recall;
//! - [`sre`]: Fontana's scaled registration error and the median over pairs;
//! - [`rre_rte`]: rotation / translation errors with per-dataset success thresholds;
//! - [`mod@registration_recall`]: the `gt.info` reader and the official 3DMatch registration
//!   recall;
//! - [`average`]: the mean over pairs and the mean of per-scene means, both reported;
//! - [`timing`]: wall time per stage of a pair and its mean.
//!
//! Every metric is pure (no IO except the explicit `gt.info` reader) and computed in f64.

pub mod average;
pub mod fmr;
pub mod registration_recall;
pub mod rre_rte;
pub mod sre;
pub mod timing;

pub use average::{Averages, averages};
pub use fmr::{
    FmrConfig, PAPER_INLIER_RATIO_THRESHOLD, PairMatchStats, feature_match_recall,
    feature_match_recall_curve, pair_match_stats, recalled_flags,
};
pub use registration_recall::{
    GtInfo, RR_RMSE_THRESHOLD_M, RecallReport, information_error, parse_gt_info, read_gt_info,
    registration_recall,
};
pub use rre_rte::{RegistrationErrors, SuccessThresholds, registration_errors};
pub use sre::{SRE_DENOMINATOR_GUARD, median, scaled_registration_error};
pub use timing::StageTimes;
