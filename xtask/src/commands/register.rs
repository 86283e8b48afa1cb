//! `cargo xtask register SRC TGT`: register two files with the classical pipeline.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use msreg_bench::render::{RegistrationView, RenderConfig, render_registration, save_png};
use msreg_geometry::io::{read_cloud, read_transform, write_ply};
use msreg_geometry::transform::matrix_rows;
use serde_json::json;
use xtask::pipeline::{NormalsTowards, PipelineConfig, auto_base_voxel, classical, evaluate};

/// Arguments of `register`.
#[derive(Debug, Args)]
pub(crate) struct RegisterArgs {
    /// The source cloud (moved onto the target).
    src: PathBuf,
    /// The target cloud.
    tgt: PathBuf,
    /// Base resolution of the data in metres (2.5 cm for 3DMatch, ~2 mm for the bunny); FPFH
    /// works at twice it. Chosen from the data when absent.
    #[arg(long)]
    voxel: Option<f32>,
    /// Descriptor.
    #[arg(long, value_enum, default_value_t = Descriptor::Fpfh)]
    descriptor: Descriptor,
    /// Robust estimator.
    #[arg(long, value_enum, default_value_t = Estimator::Ransac)]
    estimator: Estimator,
    /// Refinement after the robust estimate.
    #[arg(long, value_enum, default_value_t = Refine::Icp)]
    refine: Refine,
    /// Which way normals point: the origin of each file's frame (scans stored in their sensor
    /// frame) or each cloud's centroid (clouds in an arbitrary frame).
    #[arg(long, value_enum, default_value_t = Towards::Origin)]
    normals_towards: Towards,
    /// Ground truth: a text file with the 4x4 matrix T_tgt_from_src (`#` lines ignored).
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Write the source cloud, moved by the estimate, to this PLY file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write a picture of the registration (as given, estimate, and with --gt the ground
    /// truth) to this PNG file.
    #[arg(long)]
    render: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Accept a transform only with at least this many estimator inliers (exit status 1
    /// otherwise).
    #[arg(long, default_value_t = 3)]
    min_inliers: usize,
    /// Match at most this many random points per cloud.
    #[arg(long)]
    max_points: Option<usize>,
    /// Print exactly one JSON object on stdout (and no log).
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Descriptor {
    /// Fast Point Feature Histograms (33-d).
    Fpfh,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Estimator {
    /// Feature-matching RANSAC with edge-length and distance checks.
    Ransac,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Towards {
    /// The origin of the cloud's frame (the sensor, for scans in their sensor frame).
    Origin,
    /// The cloud's centroid.
    Centroid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Refine {
    /// Keep the robust estimate.
    None,
    /// Point-to-plane ICP on the base-voxel clouds.
    Icp,
}

pub(crate) fn run(args: &RegisterArgs) -> anyhow::Result<ExitCode> {
    let start = Instant::now();
    let src = read_cloud(&args.src)?;
    let tgt = read_cloud(&args.tgt)?;
    let gt = args.gt.as_deref().map(read_transform).transpose()?;
    let load_s = start.elapsed().as_secs_f64();

    let (base_voxel_m, voxel_auto) = match args.voxel {
        Some(v) => {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "--voxel must be a positive length in metres, got {v}"
            );
            (v, false)
        }
        None => {
            let probe = PipelineConfig::for_base_voxel(1.0, args.seed);
            let v = auto_base_voxel(&src, probe.fpfh_voxel_factor)?
                .max(auto_base_voxel(&tgt, probe.fpfh_voxel_factor)?);
            tracing::info!(voxel_m = v, "no --voxel given: chose a base voxel from the data");
            (v, true)
        }
    };
    let mut config = PipelineConfig::for_base_voxel(base_voxel_m, args.seed);
    config.refine = args.refine == Refine::Icp;
    config.max_match_points = args.max_points;
    config.min_inliers = args.min_inliers;
    config.normals_towards = match args.normals_towards {
        Towards::Origin => NormalsTowards::Origin,
        Towards::Centroid => NormalsTowards::Centroid,
    };
    let pipeline = classical(&config)?;
    let mut outcome = pipeline.run(&src, &tgt, &config)?;
    outcome.timings.load = load_s;
    outcome.timings.total = start.elapsed().as_secs_f64();

    if let Some(out) = &args.out {
        write_ply(out, &src.transformed(&outcome.t_tgt_from_src))?;
    }
    let eval = gt.map(|gt| evaluate(&outcome, &gt, config.inlier_distance_m()));
    if let Some(png) = &args.render {
        let caption = vec![format!(
            "fpfh + ransac{}: {} matches, {} inliers",
            if config.refine { " + icp" } else { "" },
            outcome.matches.len(),
            outcome.estimate.inliers.len()
        )];
        let view = RegistrationView {
            src: &src,
            tgt: &tgt,
            t_tgt_from_src_estimate: outcome.t_tgt_from_src,
            t_tgt_from_src_truth: gt,
            caption,
        };
        save_png(&render_registration(&view, &RenderConfig::standard())?, png)?;
    }
    let report = json!({
        "ok": outcome.valid,
        "T_tgt_from_src": matrix_rows(&outcome.t_tgt_from_src),
        "descriptor": "fpfh",
        "estimator": "ransac",
        "refine": if config.refine { "icp" } else { "none" },
        "voxel_m": base_voxel_m,
        "voxel_auto": voxel_auto,
        "n_src": src.len(),
        "n_tgt": tgt.len(),
        "n_correspondences": outcome.matches.len(),
        "n_inliers": outcome.estimate.inliers.len(),
        "timings_s": outcome.timings,
        "eval": eval,
    });
    if args.json {
        let mut report = report;
        if let (None, Some(map)) = (eval, report.as_object_mut()) {
            map.remove("eval");
        }
        println!("{report}");
    } else {
        print_human(&args.src, &args.tgt, &report);
    }
    Ok(if outcome.valid { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn print_human(src: &Path, tgt: &Path, report: &serde_json::Value) {
    println!("{} -> {}", src.display(), tgt.display());
    println!("valid: {}", report["ok"]);
    println!("T_tgt_from_src:");
    if let Some(rows) = report["T_tgt_from_src"].as_array() {
        for row in rows {
            let cells: Vec<String> = row
                .as_array()
                .map(|r| {
                    r.iter().map(|v| format!("{:>12.6}", v.as_f64().unwrap_or(f64::NAN))).collect()
                })
                .unwrap_or_default();
            println!("  {}", cells.join(" "));
        }
    }
    println!(
        "voxel {} m{}, {} correspondences, {} inliers",
        report["voxel_m"],
        if report["voxel_auto"] == true { " (chosen from the data)" } else { "" },
        report["n_correspondences"],
        report["n_inliers"]
    );
    if let Some(eval) = report.get("eval").filter(|e| !e.is_null()) {
        println!(
            "rotation error {:.3}°, translation error {:.4} m, inlier ratio {:.3}",
            eval["rre_deg"].as_f64().unwrap_or(f64::NAN),
            eval["rte_m"].as_f64().unwrap_or(f64::NAN),
            eval["inlier_ratio"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!("timings (s): {}", report["timings_s"]);
}
