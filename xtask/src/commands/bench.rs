//! `cargo xtask bench classical`: our classical pipeline's stages against Open3D's, side by
//! side in one run on 3DMatch redkitchen fragment 1 → 0 at 5 cm.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::Context as _;
use clap::{Args, Subcommand};
use msreg::{NormalsTowards, downsample_with_normals};
use msreg_bench::speed::{ClassicalRun, classical_run};
use msreg_geometry::PointCloud;
use msreg_geometry::fpfh::{FpfhConfig, compute_fpfh};
use msreg_geometry::transform::matrix_rows;
use msreg_io::gt_log::read_gt_log;
use msreg_io::read_cloud;
use serde_json::json;

/// Arguments of `bench`.
#[derive(Debug, Args)]
pub(crate) struct BenchArgs {
    #[command(subcommand)]
    suite: Suite,
}

#[derive(Debug, Subcommand)]
enum Suite {
    /// Voxel + normals + FPFH, RANSAC and ICP against Open3D on redkitchen 1 → 0.
    Classical(ClassicalArgs),
    /// 3×3×3 submanifold sparse convolution (forward, forward + backward, kernel map) on a
    /// synthetic indoor scene and a real 3DMatch fragment, with the dense-GEMM ceiling; with
    /// `--peers`, spconv and a PyTorch gather-GEMM-scatter on the same voxels (1 thread).
    SparseConv(SparseConvArgs),
    /// MS-SVConv descriptor extraction on a 3DMatch fragment and one training step, at each
    /// width and thread count; with `--peers`, the same network in PyTorch + spconv.
    Model(super::bench_model::ModelBenchArgs),
}

#[derive(Debug, Args)]
struct SparseConvArgs {
    /// Threads for our side (rayon).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Channels (c → c) of the cases.
    #[arg(long, num_args = 1.., default_values_t = [32, 64, 128])]
    channels: Vec<usize>,
    /// Repetitions; medians are reported.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Also run the peers (python3 with torch and spconv), one thread each.
    #[arg(long)]
    peers: bool,
    /// Print only the JSON object (the default output is the same object, pretty-printed).
    #[arg(long)]
    json: bool,
    /// Instead: time every case at 1 thread and at --threads in turn, in one process, with
    /// candle's element-wise pool at 1 thread for both (the speed-up is a lower bound).
    #[arg(long, conflicts_with = "peers")]
    scaling: bool,
}

#[derive(Debug, Args)]
struct ClassicalArgs {
    /// Threads for our side (rayon) and the peer's (OpenMP).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Repetitions; the median time of each stage is reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// FPFH voxel, metres.
    #[arg(long, default_value_t = 0.05)]
    voxel: f32,
    /// Skip the Open3D side (python3 with open3d is needed for it).
    #[arg(long)]
    no_peer: bool,
}

pub(crate) fn run(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    match &args.suite {
        Suite::Classical(a) => classical(a),
        Suite::SparseConv(a) => sparse_conv(a),
        Suite::Model(a) => super::bench_model::run(a),
    }
}

fn classical(args: &ClassicalArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.repeats > 0 && args.threads > 0,
        "--repeats and --threads must be positive"
    );
    let root = super::project_root();
    let scene = root.join("../shared/data/3dmatch/7-scenes-redkitchen");
    let (src_path, tgt_path) = (scene.join("cloud_bin_1.ply"), scene.join("cloud_bin_0.ply"));
    let gt = read_gt_log(&scene.join("gt.log"))?
        .into_iter()
        .find(|p| p.i == 0 && p.j == 1)
        .context("gt.log has no record 0 1")?
        .t_i_from_j;
    let src = read_cloud(&src_path)?;
    let tgt = read_cloud(&tgt_path)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    let runs: Vec<ClassicalRun> = pool.install(|| {
        (0..args.repeats)
            .map(|k| classical_run(&src, &tgt, &gt, args.voxel, k as u64))
            .collect::<Result<Vec<ClassicalRun>, _>>()
    })?;
    let median = |f: fn(&ClassicalRun) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let ours = json!({
        "threads": args.threads,
        "n_src_down": runs[0].n_src, "n_tgt_down": runs[0].n_tgt,
        "preprocess_s": median(|r| r.preprocess_s),
        "match_s": median(|r| r.match_s),
        "ransac_s": median(|r| r.ransac_s),
        "match_plus_ransac_s": median(|r| r.match_s + r.ransac_s),
        "icp_s": median(|r| r.icp_s),
        "ransac_rre_deg": runs.iter().map(|r| r.ransac_rre_deg).collect::<Vec<_>>(),
        "ransac_rte_m": runs.iter().map(|r| r.ransac_rte_m).collect::<Vec<_>>(),
        "icp_rre_deg": runs.iter().map(|r| r.icp_rre_deg).collect::<Vec<_>>(),
        "icp_rte_m": runs.iter().map(|r| r.icp_rte_m).collect::<Vec<_>>(),
    });
    let (peer, fpfh_agreement) = if args.no_peer {
        (serde_json::Value::Null, serde_json::Value::Null)
    } else {
        (
            run_peer(&root, &src_path, &tgt_path, &gt, args)?,
            fpfh_agreement(&root, &src, args.voxel)?,
        )
    };
    let ratio =
        |peer_key: &str, our_key: &str| match (peer[peer_key].as_f64(), ours[our_key].as_f64()) {
            (Some(p), Some(o)) if o > 0.0 => json!(p / o),
            _ => serde_json::Value::Null,
        };
    let report = json!({
        "input": "3DMatch 7-scenes-redkitchen cloud_bin_1 -> cloud_bin_0",
        "fpfh_voxel_m": args.voxel,
        "uptime": uptime(),
        "ours": ours,
        "peer": peer,
        "fpfh_agreement_with_peer": fpfh_agreement,
        "speedup_vs_peer": {
            "preprocess": ratio("preprocess_s", "preprocess_s"),
            "ransac_incl_matching": ratio("ransac_s", "match_plus_ransac_s"),
            "icp": ratio("icp_s", "icp_s"),
        },
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

fn run_peer(
    root: &Path,
    src: &Path,
    tgt: &Path,
    gt: &nalgebra::Isometry3<f64>,
    args: &ClassicalArgs,
) -> anyhow::Result<serde_json::Value> {
    let gt_file: PathBuf = root.join("target/bench_gt_0_from_1.txt");
    let rows = matrix_rows(gt);
    let text: String = rows
        .iter()
        .map(|r| r.iter().map(|v| format!("{v:.12e}")).collect::<Vec<_>>().join(" ") + "\n")
        .collect();
    std::fs::write(&gt_file, text).with_context(|| format!("writing {}", gt_file.display()))?;
    let output = Command::new("python3")
        .arg(root.join("bench/peers/open3d_classical.py"))
        .args(["--src".as_ref(), src.as_os_str(), "--tgt".as_ref(), tgt.as_os_str()])
        .args(["--gt".as_ref(), gt_file.as_os_str()])
        .args(["--voxel", &args.voxel.to_string(), "--repeats", &args.repeats.to_string()])
        .env("OMP_NUM_THREADS", args.threads.to_string())
        .output()
        .context("running python3 bench/peers/open3d_classical.py (pip install open3d)")?;
    anyhow::ensure!(
        output.status.success(),
        "the Open3D peer failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).context("parsing the peer's JSON")
}

/// Our FPFH on our downsampled source against Open3D's FPFH on the very same points and
/// normals.
fn fpfh_agreement(
    root: &Path,
    src: &PointCloud,
    voxel_m: f32,
) -> anyhow::Result<serde_json::Value> {
    let down = downsample_with_normals(src, voxel_m, 2.0 * voxel_m, NormalsTowards::Origin)?;
    let config = FpfhConfig::for_voxel(voxel_m);
    let ours = compute_fpfh(&down, &config)?;
    let cloud_file = root.join("target/bench_fpfh_cloud.ply");
    let ours_file = root.join("target/bench_fpfh_ours.txt");
    msreg_io::write_ply(&cloud_file, &down)?;
    let text: String = (0..ours.len())
        .map(|i| ours.row(i).iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(" ") + "\n")
        .collect();
    std::fs::write(&ours_file, text).with_context(|| format!("writing {}", ours_file.display()))?;
    let output = Command::new("python3")
        .arg(root.join("bench/peers/open3d_fpfh_agreement.py"))
        .args([
            "--cloud".as_ref(),
            cloud_file.as_os_str(),
            "--ours".as_ref(),
            ours_file.as_os_str(),
        ])
        .args([
            "--radius",
            &config.radius_m.to_string(),
            "--max-nn",
            &config.max_neighbors.to_string(),
        ])
        .output()
        .context("running python3 bench/peers/open3d_fpfh_agreement.py")?;
    anyhow::ensure!(
        output.status.success(),
        "the FPFH agreement check failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).context("parsing the agreement JSON")
}

fn sparse_conv(args: &SparseConvArgs) -> anyhow::Result<ExitCode> {
    use msreg_sparse_conv::bench::{
        BenchConfig, run, scaling, synthetic_indoor_scene, voxelize_points, voxels_to_text,
    };
    anyhow::ensure!(
        args.threads > 0 && args.repeats > 0,
        "--threads and --repeats must be positive"
    );
    let candle_threads = if args.scaling { 1 } else { args.threads };
    let pinned = candle_threads.to_string();
    if std::env::var("CANDLE_NUM_THREADS").ok().as_deref() != Some(pinned.as_str()) {
        // candle sizes its own element-wise pool (autograd's gradient accumulation, the
        // loss) once, from CANDLE_NUM_THREADS or else from the core count, so without this a
        // `--threads 1` run timed that glue on every core. Run again with both pools pinned.
        let status = Command::new(std::env::current_exe()?)
            .args(std::env::args_os().skip(1))
            .env("CANDLE_NUM_THREADS", &pinned)
            .env("RAYON_NUM_THREADS", &pinned)
            .status()
            .context("re-running the benchmark with CANDLE_NUM_THREADS set")?;
        return Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::FAILURE });
    }
    let root = super::project_root();
    let mut scenes =
        vec![("synthetic_indoor_2.5cm".to_string(), synthetic_indoor_scene(0.025, 0.25, 1))];
    let fragment = root.join("../shared/data/3dmatch/7-scenes-redkitchen/cloud_bin_0.ply");
    if fragment.is_file() {
        let cloud = read_cloud(&fragment)?;
        let points: Vec<[f32; 3]> = cloud.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
        scenes.push(("3dmatch_redkitchen_bin0_2.5cm".to_string(), voxelize_points(&points, 0.025)));
    } else {
        tracing::warn!(path = %fragment.display(), "not found: running the synthetic scene only");
    }
    let config = BenchConfig {
        threads: args.threads,
        channels: args.channels.clone(),
        repeats: args.repeats,
        scenes: scenes.clone(),
    };
    let mut report = if args.scaling {
        serde_json::to_value(scaling(&config)?)?
    } else {
        serde_json::to_value(run(&config)?)?
    };
    if args.peers {
        let dir = root.join("target/bench_sparse_conv");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut scene_args: Vec<std::ffi::OsString> = Vec::new();
        for (name, voxels) in &scenes {
            let file = dir.join(format!("{name}.txt"));
            std::fs::write(&file, voxels_to_text(voxels))
                .with_context(|| format!("writing {}", file.display()))?;
            scene_args.extend([
                "--voxels".into(),
                file.into_os_string(),
                "--name".into(),
                name.into(),
            ]);
        }
        let channels: Vec<String> = args.channels.iter().map(ToString::to_string).collect();
        let mut peers = serde_json::Map::new();
        for script in ["spconv_subm.py", "torch_gather_gemm.py"] {
            let output = Command::new("python3")
                .arg(root.join("bench/peers").join(script))
                .args(&scene_args)
                .args(["--threads", "1", "--repeats", &args.repeats.to_string(), "--channels"])
                .args(&channels)
                .env("OMP_NUM_THREADS", "1")
                .output()
                .with_context(|| {
                    format!("running python3 bench/peers/{script} (pip install torch spconv)")
                })?;
            anyhow::ensure!(
                output.status.success(),
                "{script} failed: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            let peer: serde_json::Value = serde_json::from_slice(&output.stdout)
                .with_context(|| format!("parsing the JSON of {script}"))?;
            peers.insert(script.trim_end_matches(".py").to_string(), peer);
        }
        let ratios = peer_ratios(&report, &peers);
        if let Some(map) = report.as_object_mut() {
            map.insert("peers".into(), serde_json::Value::Object(peers));
            map.insert("speedup_vs_peers".into(), ratios);
        }
    }
    let warnings = speed_change_warnings(&report);
    for w in &warnings {
        tracing::warn!("the machine changed speed during the run: {w}");
    }
    if let Some(map) = report.as_object_mut() {
        map.insert("speed_change_warnings".into(), warnings.into());
        map.insert("candle_threads".into(), candle_threads.into());
        map.insert("uptime".into(), uptime().into());
    }
    if args.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(ExitCode::SUCCESS)
}

/// Peer time / our time per (peer, scene, channels) for the forward and forward + backward
/// passes (higher is better for us).
fn peer_ratios(
    ours: &serde_json::Value,
    peers: &serde_json::Map<String, serde_json::Value>,
) -> serde_json::Value {
    let key =
        |c: &serde_json::Value| format!("{}/{}", c["scene"].as_str().unwrap_or("?"), c["cin"]);
    let mut out = serde_json::Map::new();
    for (peer, report) in peers {
        let mut cases = serde_json::Map::new();
        for ours_case in ours["cases"].as_array().into_iter().flatten() {
            let theirs =
                report["cases"].as_array().into_iter().flatten().find(|c| key(c) == key(ours_case));
            if let Some(theirs) = theirs {
                let ratio = |k: &str| match (theirs[k].as_f64(), ours_case[k].as_f64()) {
                    (Some(t), Some(o)) if o > 0.0 => json!(t / o),
                    _ => serde_json::Value::Null,
                };
                cases.insert(
                    key(ours_case),
                    json!({"fwd": ratio("fwd_ms"), "fwd_bwd": ratio("fwd_bwd_ms")}),
                );
            }
        }
        out.insert(peer.clone(), serde_json::Value::Object(cases));
    }
    serde_json::Value::Object(out)
}

/// Signs in a `bench sparse-conv` report that the shared machine changed speed during the run,
/// so its ratios are not to be trusted: a peer process whose dense-GEMM ceiling differs from
/// ours by more than 15 %; a forward + backward more than 10 % faster than the sum of its three
/// kernels timed alone (the parts cannot exceed the whole) or more than 15 % slower (candle's
/// glue around them was 3–8 % in steady runs); with `--scaling`, an N-thread ceiling below
/// 0.9 · N times the 1-thread one, at the start or after any case (a core that was not the
/// machine's own).
fn speed_change_warnings(report: &serde_json::Value) -> Vec<String> {
    let mut warnings = Vec::new();
    let ours = report["dense_gemm_gflops"].as_f64();
    for (peer, value) in report["peers"].as_object().into_iter().flatten() {
        if let (Some(o), Some(p)) = (ours, value["dense_gemm_gflops"].as_f64())
            && (p / o - 1.0).abs() > 0.15
        {
            warnings.push(format!(
                "{peer}'s dense ceiling {p:.1} GFLOP/s differs from ours ({o:.1}) by more than 15 %"
            ));
        }
    }
    for case in report["cases"].as_array().into_iter().flatten() {
        let ms = |k: &str| case[k].as_f64();
        if let (Some(whole), Some(f), Some(d), Some(w)) =
            (ms("fwd_bwd_ms"), ms("fwd_ms"), ms("bwd_data_ms"), ms("bwd_weight_ms"))
            && (f + d + w > 1.1 * whole || whole > 1.15 * (f + d + w))
        {
            warnings.push(format!(
                "{}/{}: forward + backward {whole:.1} ms, its kernels alone {:.1} ms",
                case["scene"].as_str().unwrap_or("?"),
                case["cin"],
                f + d + w
            ));
        }
    }
    // A scaling run's ceilings: the run's first, then the one timed after each case.
    let threads = report["threads"].as_f64().unwrap_or(1.0);
    let first = std::iter::once(("at the start".to_owned(), &report["dense_gemm_gflops"]));
    let after_each = report["cases"].as_array().into_iter().flatten().map(|case| {
        let name = format!("after {}/{}", case["scene"].as_str().unwrap_or("?"), case["channels"]);
        (name, &case["dense_gemm_gflops"])
    });
    for (when, ceilings) in first.chain(after_each) {
        if let Some(c) = ceilings.as_array()
            && let [Some(one), Some(n)] = [c[0].as_f64(), c[1].as_f64()]
            && n < 0.9 * threads * one
        {
            warnings.push(format!(
                "{when}: the {threads}-thread dense ceiling {n:.1} GFLOP/s is under 0.9 × \
                 {threads} × the 1-thread {one:.1}"
            ));
        }
    }
    warnings
}

fn uptime() -> String {
    Command::new("uptime")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_change_warnings_flag_each_sign_and_pass_a_steady_run() {
        let case = |fwd_bwd: f64| {
            json!({"scene": "s", "cin": 64, "fwd_ms": 10.0, "bwd_data_ms": 10.0,
                   "bwd_weight_ms": 10.0, "fwd_bwd_ms": fwd_bwd})
        };
        let steady = json!({"dense_gemm_gflops": 35.0, "cases": [case(32.0)],
                            "peers": {"spconv_subm": {"dense_gemm_gflops": 33.0}}});
        assert!(speed_change_warnings(&steady).is_empty());

        let drifting = json!({"dense_gemm_gflops": 35.0, "cases": [case(25.0), case(36.0)],
                              "peers": {"spconv_subm": {"dense_gemm_gflops": 20.0}}});
        let w = speed_change_warnings(&drifting);
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[0].contains("spconv_subm") && w[1].contains("25.0 ms"), "{w:?}");
        assert!(w[2].contains("36.0 ms"), "{w:?}");

        let scaling = |first: f64, after: f64| {
            json!({"threads": 2, "dense_gemm_gflops": [35.0, first],
                   "cases": [{"scene": "s", "channels": 64, "dense_gemm_gflops": [35.0, after]}]})
        };
        assert!(speed_change_warnings(&scaling(66.0, 64.0)).is_empty());
        let w = speed_change_warnings(&scaling(52.0, 66.0));
        assert!(w.len() == 1 && w[0].starts_with("at the start"), "{w:?}");
        // A second core lost during the run, after a good start.
        let w = speed_change_warnings(&scaling(66.0, 45.0));
        assert!(w.len() == 1 && w[0].starts_with("after s/64"), "{w:?}");
    }
}
