//! The shipped fine-grid object model on the three Stanford bunny pairs, through the same
//! engine as `cargo xtask eval … --voxel 0.002 --tau1 0.008 --noise-bound 0.008 --refine`
//! (docs/RESULTS.md): issue #8's bunny lines, held on every CI run.

use std::path::Path;

use msreg::DescriptorChoice;
use msreg::EstimatorKind;
use msreg_bench::datasets::Dataset;
use msreg_bench::eval::{EvalConfig, EvalReport, run};
use msreg_bench::metrics::SuccessThresholds;
use msreg_tests::shared_data;

/// The bunny pairs with `descriptor`, TEASER at an 8 mm bound (the 0.1 m of 3DMatch scaled as
/// τ1 is), then ICP; judged at 5° / 5 mm.
fn evaluate_bunny(data: &Path, descriptor: DescriptorChoice, out: &Path) -> EvalReport {
    let mut config =
        EvalConfig::paper(Dataset::Scans, &data.join("bunny"), EstimatorKind::Teaser, out);
    config.descriptor = descriptor;
    config.base_voxel_m = Some(0.002);
    config.tau1_m = 0.008;
    config.thresholds = SuccessThresholds { rotation_deg: 5.0, translation_m: 0.005 };
    config.noise_bound_m = Some(0.008);
    config.refine = true;
    let report = run(&config).unwrap();
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    assert_eq!(report.results.len(), 3, "the three consecutive bunny pairs");
    println!("{}", report.markdown);
    report
}

/// The mean inlier ratio over the three pairs: the table's `all pairs` row.
fn mean_inlier_ratio(report: &EvalReport) -> f64 {
    report.summary.as_ref().unwrap().all_pairs.inlier_ratio
}

#[test]
fn shipped_object_model_beats_fpfh_on_the_bunny_and_registers_every_pair() {
    let Some(data) = shared_data() else { return };
    let out = std::env::temp_dir().join(format!("msreg-e2e-bunny-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let model = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/msvconv-object-fine-w025.safetensors");
    let fpfh = evaluate_bunny(&data, DescriptorChoice::Fpfh, &out.join("fpfh"));
    let learned = evaluate_bunny(&data, DescriptorChoice::Msvconv { model }, &out.join("msvconv"));
    let (ours, theirs) = (mean_inlier_ratio(&learned), mean_inlier_ratio(&fpfh));
    assert!(ours > theirs, "mean inlier ratio: learned {ours:.3}, FPFH {theirs:.3}");
    for r in &learned.results {
        assert!(r.inlier_ratio > 0.05, "{}: below the FMR threshold: {r:?}", r.pair_id);
        assert!(
            r.valid && r.success,
            "{}: {:.2}° / {:.4} m after TEASER + ICP",
            r.pair_id,
            r.rre_deg,
            r.rte_m
        );
    }
    std::fs::remove_dir_all(&out).unwrap();
}
