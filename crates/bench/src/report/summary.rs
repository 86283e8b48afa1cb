//! Per-scene aggregation of [`PairResult`]s: one row per scene, the pooled row over all
//! pairs, and the mean of the scene rows (the TP3D script prints per-scene means; whether the
//! paper averages per scene or per pair is unverified, so both are given).

use std::collections::BTreeMap;

use super::PairResult;
use crate::error::{Error, Result};
use crate::metrics::{
    RR_RMSE_THRESHOLD_M, StageTimes, SuccessThresholds, averages, feature_match_recall, median,
};

/// What [`summarize`] needs besides the results.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryConfig {
    /// τ2 of the FMR column.
    pub tau2: f64,
    /// The τ2 values of the FMR curve.
    pub tau2_curve: Vec<f64>,
    /// The success thresholds the results were judged with (for the caption).
    pub thresholds: SuccessThresholds,
    /// Items the loader skipped, per scene (a column of the table).
    pub skipped_per_scene: BTreeMap<String, usize>,
}

/// One line of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Scene name, `all pairs` or `mean of scenes`.
    pub label: String,
    /// Pairs evaluated.
    pub pairs: usize,
    /// Items the loader skipped.
    pub skipped: usize,
    /// Feature-match recall at τ2.
    pub fmr: f64,
    /// Mean inlier ratio.
    pub inlier_ratio: f64,
    /// Median scaled registration error.
    pub sre_median: f64,
    /// Fraction of successful registrations (RRE and RTE thresholds).
    pub success_rate: f64,
    /// Median RRE, degrees.
    pub rre_median_deg: f64,
    /// Median RTE, metres.
    pub rte_median_m: f64,
    /// Official 3DMatch registration recall, where some pair has a gt.info record and is
    /// not consecutive.
    pub registration_recall: Option<f64>,
    /// `(successes, evaluated)` behind `registration_recall` (scene and pooled rows).
    pub rr_counts: Option<(usize, usize)>,
    /// Mean total time per pair, seconds.
    pub time_s: f64,
}

/// FMR at one τ2, both averages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FmrPoint {
    /// The threshold.
    pub tau2: f64,
    /// FMR over all pairs.
    pub over_pairs: f64,
    /// Mean of the per-scene FMRs.
    pub over_scenes: f64,
}

/// The aggregated results.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// One row per scene, in name order.
    pub scenes: Vec<Row>,
    /// Every pair pooled.
    pub all_pairs: Row,
    /// The mean of the scene rows, column by column (the count columns are the totals).
    pub mean_of_scenes: Row,
    /// FMR against τ2.
    pub fmr_curve: Vec<FmrPoint>,
    /// Mean time per stage over all pairs.
    pub stage_means: StageTimes,
    /// The configuration.
    pub config: SummaryConfig,
}

fn row(label: &str, results: &[&PairResult], tau2: f64, skipped: usize) -> Result<Row> {
    let ratios: Vec<f64> = results.iter().map(|r| r.inlier_ratio).collect();
    let n = results.len() as f64;
    let rr: Vec<bool> = results
        .iter()
        .filter_map(|r| r.rr_error)
        .map(|e| e <= RR_RMSE_THRESHOLD_M * RR_RMSE_THRESHOLD_M)
        .collect();
    let rr_counts = (!rr.is_empty()).then(|| (rr.iter().filter(|&&s| s).count(), rr.len()));
    Ok(Row {
        label: label.to_owned(),
        pairs: results.len(),
        skipped,
        fmr: feature_match_recall(&ratios, tau2)?,
        inlier_ratio: ratios.iter().sum::<f64>() / n,
        sre_median: median(&results.iter().map(|r| r.sre).collect::<Vec<_>>())?,
        success_rate: results.iter().filter(|r| r.success).count() as f64 / n,
        rre_median_deg: median(&results.iter().map(|r| r.rre_deg).collect::<Vec<_>>())?,
        rte_median_m: median(&results.iter().map(|r| r.rte_m).collect::<Vec<_>>())?,
        registration_recall: rr_counts.map(|(s, e)| s as f64 / e as f64),
        rr_counts,
        time_s: results.iter().map(|r| r.times.total_s).sum::<f64>() / n,
    })
}

fn mean_row(rows: &[Row], all: &Row) -> Row {
    let n = rows.len() as f64;
    let mean = |f: fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let rr: Vec<f64> = rows.iter().filter_map(|r| r.registration_recall).collect();
    Row {
        label: "mean of scenes".into(),
        pairs: all.pairs,
        skipped: all.skipped,
        fmr: mean(|r| r.fmr),
        inlier_ratio: mean(|r| r.inlier_ratio),
        sre_median: mean(|r| r.sre_median),
        success_rate: mean(|r| r.success_rate),
        rre_median_deg: mean(|r| r.rre_median_deg),
        rte_median_m: mean(|r| r.rte_median_m),
        registration_recall: (!rr.is_empty()).then(|| rr.iter().sum::<f64>() / rr.len() as f64),
        rr_counts: None,
        time_s: mean(|r| r.time_s),
    }
}

/// The table of `results`.
///
/// # Errors
/// [`Error::InvalidInput`] if there is no result or a value is NaN.
pub fn summarize(results: &[PairResult], config: SummaryConfig) -> Result<Summary> {
    if results.is_empty() {
        return Err(Error::InvalidInput {
            what: "results",
            reason: "no pair was evaluated".into(),
        });
    }
    let mut by_scene: BTreeMap<&str, Vec<&PairResult>> = BTreeMap::new();
    for r in results {
        by_scene.entry(&r.scene).or_default().push(r);
    }
    let skipped = |scene: &str| config.skipped_per_scene.get(scene).copied().unwrap_or(0);
    let scenes: Vec<Row> = by_scene
        .iter()
        .map(|(scene, rs)| row(scene, rs, config.tau2, skipped(scene)))
        .collect::<Result<_>>()?;
    let all: Vec<&PairResult> = results.iter().collect();
    let all_pairs = row("all pairs", &all, config.tau2, config.skipped_per_scene.values().sum())?;
    let mean_of_scenes = mean_row(&scenes, &all_pairs);
    let per_scene_ratios: Vec<Vec<f64>> =
        by_scene.values().map(|rs| rs.iter().map(|r| r.inlier_ratio).collect()).collect();
    let fmr_curve = config
        .tau2_curve
        .iter()
        .map(|&tau2| {
            let flags: Vec<Vec<f64>> = per_scene_ratios
                .iter()
                .map(|ratios| crate::metrics::recalled_flags(ratios, tau2))
                .collect();
            let a = averages(&flags)?;
            Ok(FmrPoint { tau2, over_pairs: a.over_pairs, over_scenes: a.over_scenes })
        })
        .collect::<Result<_>>()?;
    let times: Vec<StageTimes> = results.iter().map(|r| r.times).collect();
    let stage_means = StageTimes::mean(&times).unwrap_or_default();
    Ok(Summary { scenes, all_pairs, mean_of_scenes, fmr_curve, stage_means, config })
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn result(
        scene: &str,
        id: &str,
        ratio: f64,
        sre: f64,
        rre: f64,
        success: bool,
    ) -> PairResult {
        PairResult {
            scene: scene.into(),
            pair_id: id.into(),
            src: "1".into(),
            tgt: "0".into(),
            consecutive: false,
            voxel_m: 0.025,
            n_src: 10,
            n_tgt: 10,
            fmr_matches: 100,
            fmr_inliers: (ratio * 100.0) as usize,
            inlier_ratio: ratio,
            n_correspondences: 100,
            n_correspondence_inliers: None,
            n_inliers: 10,
            valid: true,
            t_tgt_from_src: [[0.0; 4]; 4],
            rre_deg: rre,
            rte_m: rre / 10.0,
            success,
            sre,
            rr_error: None,
            times: StageTimes { total_s: rre, ..StageTimes::default() },
            cached_descriptors: false,
            seen_in_training: false,
            verified: Vec::new(),
        }
    }

    /// Scene A: ratios 0.04 and 0.5 (FMR 1/2), SRE 0.1 and 0.3 (median 0.2), RRE 1 and 3
    /// (median 2), one success, RR errors 0.01 (success) and 0.09 (failure); scene B: one
    /// pair, ratio 0.2, SRE 0.05, RRE 20, a failure, no RR.
    /// Pooled: FMR 2/3, SRE median 0.1, success 1/3, RR 1/2, time (1 + 3 + 20) / 3 = 8.
    /// Mean of scenes: FMR (0.5 + 1) / 2 = 0.75, SRE (0.2 + 0.05) / 2 = 0.125, success
    /// (0.5 + 0) / 2 = 0.25, RR 0.5 (scene A only).
    #[test]
    fn hand_computed_rows() {
        let mut a1 = result("A", "1", 0.04, 0.1, 1.0, true);
        a1.rr_error = Some(0.01);
        let mut a2 = result("A", "2", 0.5, 0.3, 3.0, false);
        a2.rr_error = Some(0.09);
        let b = result("B", "1", 0.2, 0.05, 20.0, false);
        let config = SummaryConfig {
            tau2: 0.05,
            tau2_curve: vec![0.0, 0.3],
            thresholds: SuccessThresholds::three_dmatch(),
            skipped_per_scene: BTreeMap::from([("B".to_owned(), 4)]),
        };
        let s = summarize(&[a1, a2, b], config).unwrap();
        let a = &s.scenes[0];
        assert_eq!((a.label.as_str(), a.pairs, a.skipped), ("A", 2, 0));
        assert_eq!((a.fmr, a.sre_median, a.success_rate, a.rre_median_deg), (0.5, 0.2, 0.5, 2.0));
        assert_eq!((a.registration_recall, a.rr_counts), (Some(0.5), Some((1, 2))));
        assert_eq!(s.scenes[1].skipped, 4);
        assert_eq!(s.scenes[1].registration_recall, None);
        let all = &s.all_pairs;
        assert!((all.fmr - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!((all.sre_median, all.time_s, all.skipped), (0.1, 8.0, 4));
        assert!((all.success_rate - 1.0 / 3.0).abs() < 1e-15);
        let m = &s.mean_of_scenes;
        assert_eq!(
            (m.fmr, m.sre_median, m.success_rate, m.registration_recall),
            (0.75, 0.125, 0.25, Some(0.5))
        );
        // τ2 = 0: every ratio counts; τ2 = 0.3: only scene A's 0.5.
        assert_eq!(s.fmr_curve[0].over_pairs, 1.0);
        assert!((s.fmr_curve[1].over_pairs - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(s.fmr_curve[1].over_scenes, 0.25);
        assert!(summarize(&[], s.config.clone()).is_err());

        let md = crate::report::render_markdown("t", &s);
        assert!(
            md.contains(
                "| A | 2 | 0 | 0.500 | 0.270 | 0.2000 | 0.500 | 2.00 | 0.200 | 0.500 (1/2) | 2.00 |"
            ),
            "{md}"
        );
        assert!(md.contains("| **mean of scenes** | 3 | 4 | 0.750 |"), "{md}");
    }
}
