//! Wall time per stage of one evaluated pair, and the mean over pairs.

/// Seconds spent in each stage of one pair. Stages skipped thanks to a cache count 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    /// Reading the two clouds.
    pub load_s: f64,
    /// Voxel grids and normals.
    pub preprocess_s: f64,
    /// Descriptors.
    pub describe_s: f64,
    /// The feature-match statistics (FMR's mutual matches on the random subsets).
    pub fmr_s: f64,
    /// The matcher's putative correspondences.
    pub match_s: f64,
    /// Robust estimation.
    pub estimate_s: f64,
    /// Refinement (0 without it).
    pub refine_s: f64,
    /// The whole pair, metrics included.
    pub total_s: f64,
}

impl StageTimes {
    /// The stages by name, in pipeline order (`total` last).
    pub fn stages(&self) -> [(&'static str, f64); 8] {
        [
            ("load", self.load_s),
            ("preprocess", self.preprocess_s),
            ("describe", self.describe_s),
            ("fmr", self.fmr_s),
            ("match", self.match_s),
            ("estimate", self.estimate_s),
            ("refine", self.refine_s),
            ("total", self.total_s),
        ]
    }

    /// The stage-wise mean of `times`; `None` for no pair.
    pub fn mean(times: &[StageTimes]) -> Option<StageTimes> {
        if times.is_empty() {
            return None;
        }
        let n = times.len() as f64;
        let sum = |f: fn(&StageTimes) -> f64| times.iter().map(f).sum::<f64>() / n;
        Some(StageTimes {
            load_s: sum(|t| t.load_s),
            preprocess_s: sum(|t| t.preprocess_s),
            describe_s: sum(|t| t.describe_s),
            fmr_s: sum(|t| t.fmr_s),
            match_s: sum(|t| t.match_s),
            estimate_s: sum(|t| t.estimate_s),
            refine_s: sum(|t| t.refine_s),
            total_s: sum(|t| t.total_s),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_is_stage_wise() {
        let a = StageTimes { load_s: 1.0, estimate_s: 2.0, total_s: 3.0, ..StageTimes::default() };
        let b = StageTimes { load_s: 3.0, refine_s: 1.0, total_s: 5.0, ..StageTimes::default() };
        let m = StageTimes::mean(&[a, b]).unwrap();
        assert_eq!((m.load_s, m.estimate_s, m.refine_s, m.total_s), (2.0, 1.0, 0.5, 4.0));
        assert_eq!(m.stages()[0], ("load", 2.0));
        assert!(StageTimes::mean(&[]).is_none());
    }
}
