//! `cargo xtask register SRC TGT`: register two files with the classical pipeline, the robust
//! estimator chosen by `--estimator ransac|teaser|fgr` (TEASER's parameters as flags).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use msreg_bench::render::{RegistrationView, RenderConfig, render_registration, save_png};
use msreg_geometry::io::{read_cloud, read_transform, write_ply};
use msreg_geometry::ports::{DescriptorExtractor as _, RobustEstimator as _};
use msreg_geometry::transform::matrix_rows;
use msreg_model::MsSvConvExtractor;
use msreg_robust::{
    Fgr, FgrConfig, MaxCliqueMode, RotationTimGraph, Sc2, Sc2Config, ScaleMode, Teaser,
    TeaserConfig,
};
use serde_json::json;
use xtask::pipeline::{
    AnyEstimator, DescribeAt, NormalsTowards, PipelineConfig, auto_base_voxel, classical_ransac,
    classical_with, evaluate, learned_with,
};

/// Arguments of `register`.
#[derive(Debug, Args)]
pub(crate) struct RegisterArgs {
    /// The source cloud (moved onto the target).
    src: PathBuf,
    /// The target cloud.
    tgt: PathBuf,
    /// Base resolution of the data in metres (2.5 cm for 3DMatch, ~2 mm for the bunny); FPFH
    /// works at twice it. Chosen from the data when absent. With `--descriptor msvconv` it
    /// replaces the model's finest grid (the others stay in the model's ratios); absent, the
    /// model file's grids are used.
    #[arg(long)]
    voxel: Option<f32>,
    /// Descriptor.
    #[arg(long, value_enum, default_value_t = Descriptor::Fpfh)]
    descriptor: Descriptor,
    /// MS-SVConv model file (safetensors written by msreg), for `--descriptor msvconv`
    /// (default: the shipped indoor model, models/msvconv-indoor-w025.safetensors).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Robust estimator.
    #[arg(long, value_enum, default_value_t = Estimator::Ransac)]
    estimator: Estimator,
    /// TEASER parameters (used with `--estimator teaser`).
    #[command(flatten)]
    teaser: TeaserArgs,
    /// Refinement after the robust estimate.
    #[arg(long, value_enum, default_value_t = Refine::Icp)]
    refine: Refine,
    /// Which way normals point: consistently over each surface (independent of the frame a
    /// file is stored in), to the origin of each file's frame (the sensor, for scans stored
    /// in their sensor frame) or to each cloud's centroid.
    #[arg(long, value_enum, default_value_t = Towards::Consistent)]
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

/// TEASER's parameters as flags; defaults are the paper's evaluation settings
/// (`TeaserConfig::paper_3dmatch`) except the noise bound, which follows the data's scale.
#[derive(Debug, Args)]
struct TeaserArgs {
    /// TEASER noise bound β₀, metres (default: the FPFH voxel, 5 cm at 3DMatch's 2.5 cm).
    #[arg(long)]
    noise_bound: Option<f64>,
    /// TEASER cbar2 (squared ratio of the admissible residual to the noise bound).
    #[arg(long, default_value_t = 1.0)]
    cbar2: f64,
    /// Estimate the scale by TLS instead of assuming 1 (O(N²) memory).
    #[arg(long)]
    estimate_scale: bool,
    /// TEASER maximum-clique mode.
    #[arg(long, value_enum, default_value_t = CliqueMode::Exact)]
    max_clique: CliqueMode,
    /// Wall-clock limit of the exact clique search, seconds.
    #[arg(long, default_value_t = 3600.0)]
    max_clique_time_limit: f64,
    /// Rotation measurements from the clique.
    #[arg(long, value_enum, default_value_t = TimGraph::Chain)]
    rotation_tim_graph: TimGraph,
    /// GNC-TLS factor (> 1).
    #[arg(long, default_value_t = 1.4)]
    rotation_gnc_factor: f64,
    /// GNC-TLS iteration cap.
    #[arg(long, default_value_t = 100)]
    rotation_max_iterations: usize,
    /// GNC-TLS cost-change threshold, m².
    #[arg(long, default_value_t = 1e-12)]
    rotation_cost_threshold: f64,
}

impl TeaserArgs {
    fn config(&self, default_noise_bound_m: f64) -> TeaserConfig {
        TeaserConfig {
            noise_bound_m: self.noise_bound.unwrap_or(default_noise_bound_m),
            cbar2: self.cbar2,
            scale: if self.estimate_scale { ScaleMode::Estimate } else { ScaleMode::Known },
            max_clique: match self.max_clique {
                CliqueMode::Exact => MaxCliqueMode::Exact,
                CliqueMode::Heuristic => MaxCliqueMode::Heuristic,
            },
            max_clique_time_limit_s: self.max_clique_time_limit,
            rotation_tim_graph: match self.rotation_tim_graph {
                TimGraph::Chain => RotationTimGraph::Chain,
                TimGraph::Complete => RotationTimGraph::Complete,
            },
            rotation_gnc_factor: self.rotation_gnc_factor,
            rotation_max_iterations: self.rotation_max_iterations,
            rotation_cost_threshold_m2: self.rotation_cost_threshold,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum CliqueMode {
    /// Provably maximum clique (branch and bound, with the time limit).
    Exact,
    /// The greedy clique only.
    Heuristic,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TimGraph {
    /// Consecutive clique members, closed into a loop.
    Chain,
    /// Every pair of clique members.
    Complete,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Descriptor {
    /// Fast Point Feature Histograms (33-d).
    Fpfh,
    /// The learned MS-SVConv descriptor (32-d), from `--model` or the shipped indoor model.
    Msvconv,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Estimator {
    /// Feature-matching RANSAC with edge-length and distance checks.
    Ransac,
    /// TEASER: max clique, GNC-TLS rotation, adaptive-voting translation.
    Teaser,
    /// Fast Global Registration (Geman–McClure IRLS, TP3D's schedule).
    Fgr,
    /// SC²-PCR: seeds and consensus by second-order spatial compatibility (low overlap); the
    /// paper's 3DMatch lengths scaled by `--voxel` / 0.025.
    Sc2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Towards {
    /// The origin of the cloud's frame (the sensor, for scans in their sensor frame).
    Origin,
    /// The cloud's centroid.
    Centroid,
    /// Propagated over the surface, each part facing the centroid (frame-independent).
    Consistent,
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

    let learned = match args.descriptor {
        Descriptor::Fpfh => None,
        Descriptor::Msvconv => {
            let model = super::model_or_default(args.model.as_deref());
            Some((load_extractor(&model, args.voxel)?, model))
        }
    };
    let (base_voxel_m, voxel_auto) = match (args.voxel, &learned) {
        (None, Some((extractor, _))) => (extractor.model().config().grid_sizes_m[0] as f32, false),
        (Some(v), _) => {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "--voxel must be a positive length in metres, got {v}"
            );
            (v, false)
        }
        (None, None) => {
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
        Towards::Consistent => NormalsTowards::Consistent,
    };
    // RANSAC's and FGR's inlier distance, 1.5 FPFH voxels.
    let inlier_distance_m = f64::from(config.ransac_distance_voxels * config.fpfh_voxel_m());
    let estimator = match args.estimator {
        Estimator::Ransac => AnyEstimator::Ransac(classical_ransac(&config)?),
        Estimator::Teaser => {
            AnyEstimator::Teaser(Teaser::new(args.teaser.config(f64::from(config.fpfh_voxel_m())))?)
        }
        Estimator::Fgr => {
            AnyEstimator::Fgr(Fgr::new(FgrConfig { inlier_distance_m, ..FgrConfig::tp3d() })?)
        }
        Estimator::Sc2 => {
            AnyEstimator::Sc2(Sc2::new(Sc2Config::scaled_to_voxel(f64::from(config.base_voxel_m)))?)
        }
    };
    let estimator_name = estimator.name().to_string();
    let pipeline = match learned {
        None => classical_with(&config, estimator)?,
        Some((extractor, model)) => {
            config.describe_at = DescribeAt::BaseGrid;
            learned_with(&config, extractor, model, estimator)?
        }
    };
    let descriptor_name = pipeline.extractor.name().to_string();
    let mut outcome = pipeline.run(&src, &tgt, &config)?;
    outcome.timings.load = load_s;
    outcome.timings.total = start.elapsed().as_secs_f64();

    if let Some(out) = &args.out {
        write_ply(out, &src.transformed(&outcome.t_tgt_from_src))?;
    }
    let eval = gt.map(|gt| evaluate(&outcome, &gt, config.inlier_distance_m()));
    if let Some(png) = &args.render {
        let caption = vec![format!(
            "{descriptor_name} + {estimator_name}{}: {} matches, {} inliers",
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
    let stage_inliers: serde_json::Map<String, serde_json::Value> = outcome
        .estimate
        .stages
        .iter()
        .map(|s| (s.stage.to_string(), s.inliers.len().into()))
        .collect();
    let report = json!({
        "ok": outcome.valid,
        "T_tgt_from_src": matrix_rows(&outcome.t_tgt_from_src),
        "descriptor": descriptor_name,
        "estimator": estimator_name,
        "refine": if config.refine { "icp" } else { "none" },
        "voxel_m": base_voxel_m,
        "voxel_auto": voxel_auto,
        "n_src": src.len(),
        "n_tgt": tgt.len(),
        "n_correspondences": outcome.matches.len(),
        "n_inliers": outcome.estimate.inliers.len(),
        "stage_inliers": stage_inliers,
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

/// The model at `path`, its grids rescaled so that the finest is `voxel` (`--voxel`) when given.
fn load_extractor(path: &Path, voxel: Option<f32>) -> anyhow::Result<MsSvConvExtractor> {
    let (mut extractor, file) = MsSvConvExtractor::from_file(path)?;
    if let Some(v) = voxel {
        anyhow::ensure!(
            v.is_finite() && v > 0.0,
            "--voxel must be a positive length in metres, got {v}"
        );
        extractor = extractor.with_finest_grid(f64::from(v))?;
    }
    tracing::info!(
        model = %path.display(),
        name = file.config.name,
        grids_m = ?extractor.model().config().grid_sizes_m,
        "loaded the learned descriptor"
    );
    Ok(extractor)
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
    println!("estimator {}, inliers per stage: {}", report["estimator"], report["stage_inliers"]);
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
