//! Hypothesis verification on the dense clouds: a wrong hypothesis ranked first by the
//! estimator loses to a right one ranked second.
#![allow(clippy::unwrap_used, reason = "tests: a panic is a failure")]

use msreg::free_space::FreeSpaceRule;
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

/// What a sensor at the origin sees of a wall at z = 3 m (2 m × 2 m) with a 0.6 m box whose
/// front face is at z = 2.2 m: the box's front face and the wall around its shadow, every
/// 2.5 cm.
fn wall_and_box() -> msreg_geometry::PointCloud {
    use nalgebra::Point3;
    let mut points = Vec::new();
    for i in -40..=40 {
        for j in -40..=40 {
            let (x, y) = (i as f32 * 0.025, j as f32 * 0.025);
            // The box spans x, y in [-0.3, 0.3] at z 2.2: it hides the wall within
            // [-0.3, 0.3] · 3 / 2.2 of the axis.
            let shadow = 0.3 * 3.0 / 2.2;
            if x.abs() > shadow || y.abs() > shadow {
                points.push(Point3::new(x, y, 3.0));
            }
            if x.abs() <= 0.3 && y.abs() <= 0.3 {
                points.push(Point3::new(x, y, 2.2));
            }
        }
    }
    msreg_geometry::PointCloud::new(points)
}

#[test]
fn with_known_sensors_a_hypothesis_that_puts_points_in_free_space_loses() {
    let scan = wall_and_box();
    // A slide along the wall: the wall still fits, the box stands where the sensor saw the
    // wall. The matches favour it: 30 fit it, 10 fit the truth (the identity).
    let slide = Isometry3::translation(0.5, 0.0, 0.0);
    let truth = Isometry3::identity();
    let wall: Vec<_> =
        (0..30).map(|k| nalgebra::Point3::new(-0.9 + 0.025 * f64::from(k), 0.8, 3.0)).collect();
    let mut src = wall.clone();
    let mut tgt: Vec<_> = wall.iter().map(|p| slide * p).collect();
    for k in 0..10 {
        let p = nalgebra::Point3::new(0.9, -0.9 + 0.05 * f64::from(k), 3.0);
        src.push(p);
        tgt.push(p);
    }
    let matches = MatchedPoints::new(src, tgt).unwrap();

    let mut config = PipelineConfig::for_base_voxel(0.025, 0);
    config.verify_hypotheses = Some(2);
    config.sensors_at_origin = true;
    let pipeline = classical(&config).unwrap().with_estimator(Fixed(vec![slide, truth]));
    let prepared = msreg::prepare(&scan, &config).unwrap();
    assert_eq!(prepared.viewpoint, Some(nalgebra::Point3::origin()));

    let found = pipeline.estimate_and_refine(&matches, &prepared, &prepared, &config).unwrap();
    assert_eq!(found.candidates.len(), 2);
    let fraction = |i: usize| found.candidates[i].free_space.unwrap().fraction();
    assert!(fraction(0) > 0.05, "the slide puts the box in free space: {}", fraction(0));
    assert!(fraction(1) < 0.01, "the truth does not: {}", fraction(1));
    assert!(found.candidates[0].matches_within_voxel > found.candidates[1].matches_within_voxel);
    assert_eq!(found.chosen_candidate, Some(1));
    assert!(translation_error_m(&found.t_tgt_from_src(), &truth) < 0.05);

    // Free space ignored (every hypothesis admitted), the better supported slide wins.
    config.free_space.rule = FreeSpaceRule::Threshold { max_fraction: 1.0 };
    let found = pipeline.estimate_and_refine(&matches, &prepared, &prepared, &config).unwrap();
    assert_eq!(found.chosen_candidate, Some(0));

    // Sensors unknown: no free-space count.
    config.sensors_at_origin = false;
    let unknown = msreg::prepare(&scan, &config).unwrap();
    assert_eq!(unknown.viewpoint, None);
    let found = pipeline.estimate_and_refine(&matches, &unknown, &unknown, &config).unwrap();
    assert!(found.candidates.iter().all(|c| c.free_space.is_none()));

    // Settings out of range are errors.
    config.sensors_at_origin = true;
    config.free_space.rule = FreeSpaceRule::Threshold { max_fraction: 1.5 };
    assert!(pipeline.estimate_and_refine(&matches, &prepared, &prepared, &config).is_err());
}
