//! Short timings in release, opt-in through environment variables (STYLE: heavy suites are
//! gated, not ignored):
//! `MSREG_TIMING=1 cargo test --release -p msreg-sparse-conv --test it timing -- --nocapture --test-threads=1`.
//! Without the variables only tiny smoke runs check the reports' shape.

use msreg_sparse_conv::CoordSet;
use msreg_sparse_conv::bench::{
    BenchConfig, run, scaling, synthetic_indoor_scene, voxelize_points,
};

/// The xyz of a binary little-endian PLY whose vertices are exactly `float x, y, z` (the
/// 3DMatch fragments); `None` if the file is absent or has another layout.
fn read_xyz_ply(path: &std::path::Path) -> Option<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).ok()?;
    let end = bytes.windows(11).position(|w| w == b"end_header\n")? + 11;
    let header = std::str::from_utf8(&bytes[..end]).ok()?;
    let want = [
        "format binary_little_endian 1.0",
        "property float x",
        "property float y",
        "property float z",
    ];
    let props = header.lines().filter(|l| l.starts_with("property")).count();
    if !want.iter().all(|w| header.contains(w)) || props != 3 {
        return None;
    }
    let n: usize =
        header.lines().find_map(|l| l.strip_prefix("element vertex "))?.trim().parse().ok()?;
    let body = bytes.get(end..end + 12 * n)?;
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    Some(body.chunks_exact(12).map(|p| [f(&p[0..4]), f(&p[4..8]), f(&p[8..12])]).collect())
}

/// `MSREG_TIMING=1`: 64 → 64 on the synthetic scene; `MSREG_TIMING=full`: 32, 64 and 128
/// channels on the synthetic scene and on 3DMatch `7-scenes-redkitchen/cloud_bin_0` (2.5 cm),
/// each at 1 and 2 threads, printed as the benchmark's JSON (run in release, alone). Both
/// thread counts share this process's candle element-wise pool (sized once, from
/// `CANDLE_NUM_THREADS`), so the 1-thread forward + backward is not a true 1-thread figure;
/// `cargo xtask bench sparse-conv` is the acceptance measurement.
#[test]
fn timing_sparse_conv_cases() {
    let mode = std::env::var("MSREG_TIMING").ok();
    let timed = mode.is_some();
    let full = mode.as_deref() == Some("full");
    let synthetic = if timed {
        synthetic_indoor_scene(0.025, 0.25, 1)
    } else {
        synthetic_indoor_scene(0.2, 0.25, 1)
    };
    let mut scenes = vec![("synthetic_indoor_2.5cm".to_string(), synthetic)];
    if full {
        let ply = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/3dmatch/7-scenes-redkitchen/cloud_bin_0.ply");
        if let Some(points) = read_xyz_ply(&ply) {
            scenes.push(("3dmatch_redkitchen_bin0_2.5cm".into(), voxelize_points(&points, 0.025)));
        }
    }
    let channels = if full { vec![32, 64, 128] } else { vec![64] };
    for threads in [1, 2] {
        let config = BenchConfig {
            threads,
            channels: channels.clone(),
            repeats: if timed { 5 } else { 1 },
            scenes: scenes.clone(),
        };
        let report = run(&config).unwrap();
        assert_eq!(report.cases.len(), scenes.len() * channels.len());
        for (case, (_, voxels)) in
            report.cases.iter().zip(scenes.iter().flat_map(|s| channels.iter().map(move |_| s)))
        {
            assert_eq!(case.voxels, voxels.len());
            assert!(case.pairs >= case.voxels && case.fwd_ms > 0.0 && case.gflops_fwd > 0.0);
        }
        if timed {
            println!("{}", serde_json::to_string(&report).unwrap());
        }
    }
}

/// The interleaved 1-against-2-thread report on a tiny scene: one case per channel count,
/// positive times, speed-ups that are the ratios of the reported medians, a ceiling per case.
#[test]
fn scaling_report_on_a_tiny_scene() {
    let config = BenchConfig {
        threads: 2,
        channels: vec![8, 16],
        repeats: 1,
        scenes: vec![("tiny".into(), synthetic_indoor_scene(0.2, 0.25, 1))],
    };
    let report = scaling(&config).unwrap();
    assert_eq!(report.threads, 2);
    assert!(report.dense_gemm_gflops.iter().all(|g| *g > 0.0));
    assert_eq!(report.cases.iter().map(|c| c.channels).collect::<Vec<_>>(), [8, 16]);
    for c in &report.cases {
        assert_eq!(c.voxels, CoordSet::from_coords(&config.scenes[0].1).unwrap().0.len());
        assert!(
            c.fwd_ms_1 > 0.0 && c.fwd_ms_n > 0.0 && c.fwd_bwd_ms_1 > 0.0 && c.fwd_bwd_ms_n > 0.0
        );
        assert!((c.fwd_speedup - c.fwd_ms_1 / c.fwd_ms_n).abs() < 1e-12);
        assert!((c.fwd_bwd_speedup - c.fwd_bwd_ms_1 / c.fwd_bwd_ms_n).abs() < 1e-12);
        assert!(c.dense_gemm_gflops.iter().all(|g| *g > 0.0), "each case's own ceilings");
    }
}

#[test]
fn ply_reader_and_voxeliser_on_a_tiny_file() {
    let dir = std::env::temp_dir().join(format!("msreg-sc-ply-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("t.ply");
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [0.01f32, 0.02, -0.01, 0.012, 0.03, -0.001, 0.06, 0.0, 0.0] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(&path, bytes).unwrap();
    let pts = read_xyz_ply(&path).unwrap();
    assert_eq!(pts.len(), 3);
    let vox = voxelize_points(&pts, 0.025);
    use msreg_sparse_conv::VoxelCoord;
    assert_eq!(
        vox,
        vec![
            VoxelCoord::new(0, 0, 0, -1),
            VoxelCoord::new(0, 0, 1, -1),
            VoxelCoord::new(0, 2, 0, 0)
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `MSREG_PROFILE=fwd|data|weight|fwdbwd` (`MSREG_PROFILE_C` channels, default 64): runs one
/// pass 40 times on one thread, for `perf record`.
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
    let c: usize = std::env::var("MSREG_PROFILE_C").ok().and_then(|v| v.parse().ok()).unwrap_or(64);
    let x = Tensor::ones((set.len(), c), candle_core::DType::F32, &Device::Cpu).unwrap();
    let w = Tensor::ones((27, c, c), candle_core::DType::F32, &Device::Cpu).unwrap();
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
