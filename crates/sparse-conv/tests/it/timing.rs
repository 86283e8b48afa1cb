//! A short timing of the 64 → 64 submanifold case on the synthetic ~50k-voxel scene at 1 and
//! 2 threads, printed as the benchmark's JSON. Set `MSREG_TIMING=1` and run in release:
//! `MSREG_TIMING=1 cargo test --release -p msreg-sparse-conv --test it timing -- --nocapture`.
//! Without the variable only a tiny smoke run checks the report's shape.

use msreg_sparse_conv::bench::{BenchConfig, run, synthetic_indoor_scene};

#[test]
fn timing_64_channels_synthetic_scene() {
    let timed = std::env::var_os("MSREG_TIMING").is_some();
    let scene = if timed {
        synthetic_indoor_scene(0.025, 0.25, 1)
    } else {
        synthetic_indoor_scene(0.2, 0.25, 1)
    };
    for threads in [1, 2] {
        let config = BenchConfig {
            threads,
            channels: vec![64],
            repeats: if timed { 7 } else { 1 },
            scenes: vec![("synthetic_indoor".into(), scene.clone())],
        };
        let report = run(&config).unwrap();
        assert_eq!(report.cases.len(), 1);
        let case = &report.cases[0];
        assert_eq!(case.voxels, scene.len());
        assert!(case.pairs >= case.voxels && case.fwd_ms > 0.0 && case.gflops_fwd > 0.0);
        if timed {
            println!("{}", serde_json::to_string(&report).unwrap());
        }
    }
}
