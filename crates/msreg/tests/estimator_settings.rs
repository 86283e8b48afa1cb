//! The builder's estimator edits reach the estimator the registration runs: each edit starts
//! from the pipeline's defaults at the pair's voxel and changes what it names only.
#![allow(clippy::unwrap_used, reason = "tests: a panic is a failure")]

use msreg::estimator::{AnyEstimator, mac_config, sc2_config};
use msreg::{EstimatorKind, PipelineConfig, Registration};
use msreg_robust::{MacConfig, Sc2Config};

#[test]
fn sc2_and_mac_edits_start_from_the_scaled_defaults() {
    // A 5 cm base voxel: the papers' 0.1 m lengths become 0.2 m.
    let config = PipelineConfig::for_base_voxel(0.05, 0);
    assert!((sc2_config(&config).compatibility_m - 0.2).abs() < 1e-6);
    assert!((mac_config(&config).inlier_distance_m - 0.2).abs() < 1e-6);

    let sc2 = Registration::builder()
        .estimator(EstimatorKind::Sc2)
        .sc2(|c| Sc2Config { consensus_size: 7, ..c })
        .build()
        .unwrap();
    let AnyEstimator::Sc2(e) = sc2.estimator_for(&config).unwrap() else { panic!("not SC²") };
    assert_eq!(*e.config(), Sc2Config { consensus_size: 7, ..sc2_config(&config) });

    let mac = Registration::builder()
        .estimator(EstimatorKind::Mac)
        .mac(|c| MacConfig { max_graph_nodes: 50, ..c })
        .build()
        .unwrap();
    let AnyEstimator::Mac(e) = mac.estimator_for(&config).unwrap() else { panic!("not MAC") };
    assert_eq!(*e.config(), MacConfig { max_graph_nodes: 50, ..mac_config(&config) });

    // An edit for another estimator changes nothing; an invalid edit is an error, not a panic.
    let ransac = Registration::builder().sc2(|c| Sc2Config { consensus_size: 7, ..c });
    let ransac = ransac.build().unwrap();
    assert!(matches!(ransac.estimator_for(&config).unwrap(), AnyEstimator::Ransac(_)));
    let bad = Registration::builder()
        .estimator(EstimatorKind::Sc2)
        .sc2(|c| Sc2Config { consensus_size: 2, ..c })
        .build()
        .unwrap();
    let err = bad.estimator_for(&config).unwrap_err().to_string();
    assert!(err.contains("consensus_size"), "{err}");
}
