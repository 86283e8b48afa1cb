//! `cargo xtask register SRC TGT`: register two files through `msreg::Registration` (the
//! one-call API), the robust estimator chosen by `--estimator` (TEASER's parameters as flags).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use msreg::{
    DescriptorChoice, DescriptorKind, EstimatorKind, NormalsTowards, Registration, evaluate,
};
use msreg_geometry::ports::DescriptorExtractor as _;
use msreg_geometry::transform::matrix_rows;
use msreg_io::{read_cloud, read_transform, write_ply};
use msreg_robust::{MaxCliqueMode, RotationTimGraph, ScaleMode, TeaserConfig};
use msreg_viz::render::{RegistrationView, RenderConfig, render_registration, save_png};
use serde_json::json;

use super::estimator_args::{MacArgs, Sc2Args};

/// Arguments of `register`.
#[derive(Debug, Args)]
pub struct RegisterArgs {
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
    #[arg(long, value_enum, default_value_t = DescriptorKind::Fpfh)]
    descriptor: DescriptorKind,
    /// MS-SVConv model file (safetensors written by msreg), for `--descriptor msvconv`
    /// (default: the shipped general model, models/msvconv-general-hist.safetensors).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Robust estimator.
    #[arg(long, value_enum, default_value_t = EstimatorKind::Ransac)]
    estimator: EstimatorKind,
    /// TEASER parameters (used with `--estimator teaser`).
    #[command(flatten)]
    teaser: TeaserArgs,
    /// SC²-PCR parameters (used with `--estimator sc2`).
    #[command(flatten)]
    sc2: Sc2Args,
    /// MAC parameters (used with `--estimator mac`).
    #[command(flatten)]
    mac: MacArgs,
    /// Refinement after the robust estimate.
    #[arg(long, value_enum, default_value_t = Refine::Icp)]
    refine: Refine,
    /// Which way normals point: consistently over each surface (independent of the frame a
    /// file is stored in), to the origin of each file's frame (the sensor, for scans stored
    /// in their sensor frame) or to each cloud's centroid.
    #[arg(long, value_enum, default_value_t = NormalsTowards::Consistent)]
    normals_towards: NormalsTowards,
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
    /// Give the estimator the K nearest descriptors of every point in both directions (the
    /// 5000 most confident by a soft ratio test) instead of the mutual matches: more inliers
    /// at low overlap.
    #[arg(long, value_name = "K")]
    knn: Option<usize>,
    /// Verify the estimator's best K hypotheses on the dense clouds: each refined by ICP;
    /// with `--sensors-at-origin` the best supported one that respects the sensors' free
    /// space wins, otherwise the highest fitness (SC²-PCR and MAC offer several hypotheses,
    /// the others one).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u16).range(1..))]
    verify: Option<u16>,
    /// Both files are in their sensors' frames (a depth frame, a fused fragment in its
    /// first camera's, a range scan): `--verify` then reads what each sensor saw through.
    #[arg(long)]
    sensors_at_origin: bool,
    /// With `--sensors-at-origin`: discount each hypothesis's support by (1 − its free-space
    /// fraction)^POWER instead of setting aside those above 5 % (10 did best held out).
    #[arg(long, value_name = "POWER", requires = "sensors_at_origin",
          value_parser = crate::commands::eval::discount_power)]
    free_space_discount: Option<f64>,
    /// Print exactly one JSON object on stdout (and no log).
    #[arg(long)]
    pub(crate) json: bool,
}

/// TEASER's parameters as flags; defaults are the paper's evaluation settings
/// (`msreg::estimator::teaser_config`: `TeaserConfig::paper_3dmatch` with the noise bound
/// scaled to the data), the same as `eval` and `demo` use.
#[derive(Debug, Clone, Args)]
struct TeaserArgs {
    /// TEASER noise bound β₀, metres (default: 0.1 scaled by voxel / 0.025, the paper's 10 cm
    /// at 3DMatch's 2.5 cm).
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
    /// Keep TEASER++'s voted translation: no least-squares refit on the translation inliers.
    #[arg(long)]
    no_polish: bool,
}

impl TeaserArgs {
    /// `defaults` (the pipeline's at the pair's voxel) with these flags applied.
    fn apply(&self, defaults: TeaserConfig) -> TeaserConfig {
        TeaserConfig {
            noise_bound_m: self.noise_bound.unwrap_or(defaults.noise_bound_m),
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
            polish: defaults.polish && !self.no_polish,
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

    let registration = builder(args).build()?;
    if let Some(grid_m) = registration.descriptor().finest_grid_m() {
        tracing::info!(
            grid_m,
            descriptor = registration.descriptor().fingerprint(),
            "loaded the learned descriptor"
        );
    }
    let estimator_name = args.estimator.name();
    let descriptor_name = registration.descriptor().name().to_string();
    let registered = registration.register(&src, &tgt)?;
    let (config, voxel_auto) = (&registered.config, registered.voxel_from_data);
    let base_voxel_m = config.base_voxel_m;
    let mut outcome = registered.outcome.clone();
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

/// The one-call API configured by the flags: what a library user would write for the same
/// run (the e2e tests check both give the same transform).
pub(crate) fn builder(args: &RegisterArgs) -> msreg::RegistrationBuilder {
    let descriptor = match args.descriptor {
        DescriptorKind::Fpfh => DescriptorChoice::Fpfh,
        DescriptorKind::Msvconv => {
            DescriptorChoice::Msvconv { model: super::model_or_default(args.model.as_deref()) }
        }
    };
    let (teaser, sc2, mac) = (args.teaser.clone(), args.sc2.overrides(), args.mac.overrides());
    let mut builder = Registration::builder()
        .descriptor(descriptor)
        .estimator(args.estimator)
        .refine(args.refine == Refine::Icp)
        .normals_towards(args.normals_towards)
        .seed(args.seed)
        .min_inliers(args.min_inliers)
        .teaser(move |defaults| teaser.apply(defaults))
        .sc2(move |defaults| sc2.apply(defaults))
        .mac(move |defaults| mac.apply(defaults));
    if let Some(v) = args.voxel {
        builder = builder.voxel_m(v);
    }
    if let Some(n) = args.max_points {
        builder = builder.max_match_points(n);
    }
    if let Some(k) = args.knn {
        builder = builder.knn(k);
    }
    if let Some(k) = args.verify {
        builder = builder.verify_hypotheses(usize::from(k));
    }
    if let Some(power) = args.free_space_discount {
        builder = builder.free_space_rule(msreg::free_space::FreeSpaceRule::Discount { power });
    }
    builder.sensors_at_origin(args.sensors_at_origin)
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
