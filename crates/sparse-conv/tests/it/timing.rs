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

/// `MSREG_PROFILE=fwd|data|weight|fwdbwd`: runs one pass 40 times on one thread, for `perf record`.
/// Without the variable it runs the pass once on a tiny scene.
#[test]
fn profile_one_pass() {
    use std::sync::Arc;

    use candle_core::{Device, Tensor, Var};
    use msreg_sparse_conv::{
        ConvDirection, CoordSet, KernelMap, sparse_conv, sparse_conv_data_grad,
        sparse_conv_weight_grad,
    };
    let which = std::env::var("MSREG_PROFILE").ok();
    let (scene, loops) = match which {
        Some(_) => (synthetic_indoor_scene(0.025, 0.25, 1), 40),
        None => (synthetic_indoor_scene(0.2, 0.25, 1), 1),
    };
    let (set, _) = CoordSet::from_coords(&scene).unwrap();
    let map = Arc::new(KernelMap::build(&set, &set, 3, 1).unwrap());
    let x = Tensor::ones((set.len(), 64), candle_core::DType::F32, &Device::Cpu).unwrap();
    let w = Tensor::ones((27, 64, 64), candle_core::DType::F32, &Device::Cpu).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        for _ in 0..loops {
            let out = match which.as_deref() {
                Some("data") => sparse_conv_data_grad(&x, &w, &map, ConvDirection::Forward),
                Some("weight") => sparse_conv_weight_grad(&x, &x, &map, ConvDirection::Forward),
                Some("fwdbwd") => {
                    let (xv, wv) = (Var::from_tensor(&x).unwrap(), Var::from_tensor(&w).unwrap());
                    let y =
                        sparse_conv(xv.as_tensor(), wv.as_tensor(), &map, ConvDirection::Forward);
                    y.inspect(|y| {
                        y.sum_all().unwrap().backward().unwrap();
                    })
                }
                _ => sparse_conv(&x, &w, &map, ConvDirection::Forward),
            };
            assert!(out.unwrap().dims()[0] > 0);
        }
    });
}

/// Fused BatchNorm+ReLU against candle-nn's training-mode `BatchNorm` + `relu`, forward and
/// backward at 51k × 128 (`MSREG_TIMING=1`, release); a small size otherwise. Both must give
/// the same output.
#[test]
fn batch_norm_timing_fused_vs_candle_nn() {
    use std::time::Instant;

    use candle_core::{DType, Device, Tensor, Var};
    use candle_nn::ModuleT as _;
    use msreg_sparse_conv::{StatsSource, batch_norm_relu, batch_stats};

    let timed = std::env::var_os("MSREG_TIMING").is_some();
    let (n, c) = if timed { (51_000, 128) } else { (500, 16) };
    let dev = Device::Cpu;
    let x = Var::from_tensor(&Tensor::randn(0.5f32, 2.0, (n, c), &dev).unwrap()).unwrap();
    let vm = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &dev);
    let bn = candle_nn::batch_norm(c, candle_nn::BatchNormConfig::default(), vb).unwrap();
    let gamma = Var::ones(c, DType::F32, &dev).unwrap();
    let beta = Var::zeros(c, DType::F32, &dev).unwrap();
    let reps = if timed { 5 } else { 1 };
    let time = |f: &dyn Fn() -> Tensor| {
        let mut best = f64::MAX;
        let mut y = f();
        for _ in 0..reps {
            let t = Instant::now();
            y = f();
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        (best, y)
    };
    let (fused_ms, y_fused) = time(&|| {
        let (mean, var) = batch_stats(x.as_tensor()).unwrap();
        let y = batch_norm_relu(
            x.as_tensor(),
            gamma.as_tensor(),
            beta.as_tensor(),
            (&mean, &var),
            1e-5,
            true,
            StatsSource::Batch,
        )
        .unwrap();
        y.sum_all().unwrap().backward().unwrap();
        y
    });
    let (candle_ms, y_candle) = time(&|| {
        let y = bn.forward_t(x.as_tensor(), true).unwrap().relu().unwrap();
        y.sum_all().unwrap().backward().unwrap();
        y
    });
    let d =
        crate::common::rel_diff(&crate::common::flat(&y_fused), &crate::common::flat(&y_candle));
    assert!(d < 1e-4, "fused and candle-nn BatchNorm differ by {d:e}");
    if timed {
        println!(
            "batch_norm {n}x{c} fwd+bwd best of {reps}: fused {fused_ms:.1} ms, candle-nn {candle_ms:.1} ms"
        );
    }
}
