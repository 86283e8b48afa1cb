//! Hypothesis verification on the dense clouds: a wrong hypothesis ranked first by the
//! estimator loses to a right one ranked second.
#![allow(clippy::unwrap_used, reason = "tests: a panic is a failure")]

use msreg::{PipelineConfig, classical};
use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use nalgebra::{Isometry3, Vector3};

/// Offers fixed transforms as its ranked hypotheses, the first as its estimate.
struct Fixed(Vec<Isometry3<f64>>);

impl Fixed {
    fn as_estimate(t: &Isometry3<f64>) -> Estimate {
        let inliers: Vec<u32> = (0..10).collect();
        Estimate {
            t_tgt_from_src: *t,
            valid: true,
            stages: vec![StageInliers { stage: "fixed", inliers: inliers.clone() }],
            inliers,
        }
    }
}

impl RobustEstimator for Fixed {
    type Error = std::convert::Infallible;

    fn name(&self) -> &str {
        "fixed"
    }

    fn estimate(&self, _: &MatchedPoints) -> Result<Estimate, Self::Error> {
        Ok(Self::as_estimate(&self.0[0]))
    }

    fn hypotheses(&self, _: &MatchedPoints, max: usize) -> Result<Vec<Estimate>, Self::Error> {
        Ok(self.0.iter().take(max).map(Self::as_estimate).collect())
    }
}

#[test]
fn the_hypothesis_with_the_best_dense_fitness_wins() {
    let pair = demo_pair(7).unwrap();
    let truth = pair.t_tgt_from_src;
    // 40° and 1 m off: beyond ICP's reach, so only the right hypothesis refines onto the truth.
    let wrong =
        Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::z() * 40f64.to_radians()) * truth;
    let mut config = PipelineConfig::for_base_voxel(0.05, 0);
    let estimator = Fixed(vec![wrong, truth]);
    let pipeline = classical(&config).unwrap().with_estimator(estimator);

    let unverified = pipeline.run(&pair.src, &pair.tgt, &config).unwrap();
    assert!(rotation_error_deg(&unverified.t_tgt_from_src, &truth) > 20.0);

    config.verify_hypotheses = Some(2);
    let verified = pipeline.run(&pair.src, &pair.tgt, &config).unwrap();
    assert!(verified.valid);
    assert!(rotation_error_deg(&verified.t_tgt_from_src, &truth) < 1.0);
    assert!(translation_error_m(&verified.t_tgt_from_src, &truth) < 0.05);
    assert_eq!(verified.estimate.t_tgt_from_src, truth, "the second hypothesis was chosen");

    // One hypothesis verified is the unverified run.
    config.verify_hypotheses = Some(1);
    let one = pipeline.run(&pair.src, &pair.tgt, &config).unwrap();
    assert_eq!(one.t_tgt_from_src, unverified.t_tgt_from_src);

    config.refine = false;
    config.verify_hypotheses = Some(2);
    let no_refiner = classical(&config).unwrap().with_estimator(Fixed(vec![wrong, truth]));
    let err = no_refiner.run(&pair.src, &pair.tgt, &config).unwrap_err().to_string();
    assert!(err.contains("refine"), "{err}");
}
