//! Plugs an estimator of one's own into the pipeline: anything that implements
//! `RobustEstimator` replaces RANSAC with `Pipeline::with_estimator`. This one wraps
//! another estimator and refits the transform (Kabsch) on the matches within a tighter
//! distance of its estimate, as a caller might to trade robustness for precision.
//!
//! ```sh
//! cargo run --release -p msreg --example custom_estimator
//! ```
#![allow(clippy::print_stdout, reason = "an example prints its result")]

use msreg::{EstimatorKind, PipelineConfig, classical, estimator::ransac_config};
use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_robust::{Ransac, kabsch};

/// `inner`'s estimate, refitted on the matches within `distance_m` of it.
struct Refit<E> {
    inner: E,
    distance_m: f64,
}

impl<E: RobustEstimator<Error = msreg_robust::Error>> RobustEstimator for Refit<E> {
    // Any `Error + Send + Sync + 'static` type will do; the pipeline reports it as the
    // `estimate` stage's. Kabsch's and the inner estimator's are this one.
    type Error = msreg_robust::Error;

    fn name(&self) -> &str {
        "refit"
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate, Self::Error> {
        let mut estimate = self.inner.estimate(matches)?;
        if !estimate.valid {
            return Ok(estimate);
        }
        let close: Vec<u32> = (0..matches.len())
            .filter(|&i| {
                let moved = estimate.t_tgt_from_src * matches.src()[i];
                (moved - matches.tgt()[i]).norm() < self.distance_m
            })
            .map(|i| i as u32)
            .collect();
        // Kabsch needs three points; fewer means the inner estimate stands as it is.
        if close.len() >= 3 {
            let pick = |pts: &[nalgebra::Point3<f64>]| -> Vec<_> {
                close.iter().map(|&i| pts[i as usize]).collect()
            };
            estimate.t_tgt_from_src = kabsch(&pick(matches.src()), &pick(matches.tgt()))?;
            estimate.stages.push(StageInliers { stage: "refit", inliers: close.clone() });
            estimate.inliers = close;
        }
        Ok(estimate)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let pair = demo_pair(7)?;
    let mut config = PipelineConfig::for_base_voxel(0.05, 0);
    config.refine = false; // show the estimator's own accuracy
    let refit = Refit { inner: Ransac::new(ransac_config(&config))?, distance_m: 0.05 };
    let pipeline = classical(&config)?.with_estimator(refit);
    let outcome = pipeline.run(&pair.src, &pair.tgt, &config)?;
    println!(
        "{} (instead of {}): valid {}, {} inliers, rotation error {:.2}°, translation error {:.3} m",
        pipeline.estimator.name(),
        EstimatorKind::Ransac,
        outcome.valid,
        outcome.estimate.inliers.len(),
        rotation_error_deg(&outcome.t_tgt_from_src, &pair.t_tgt_from_src),
        translation_error_m(&outcome.t_tgt_from_src, &pair.t_tgt_from_src)
    );
    Ok(())
}
