//! `cargo xtask demo`: register an embedded synthetic scan pair, and the real 3DMatch pair
//! when `../shared/data` is present, each twice: with the shipped MS-SVConv model + TEASER
//! and with FPFH + RANSAC beside it, both refined by ICP as `cargo xtask register` does by
//! default (the robust estimate's own error is printed before ICP's).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use msreg::{
    AnyEstimator, DescribeAt, EstimatorKind, Outcome, PipelineConfig, classical_with, evaluate,
    learned_with,
};
use msreg_geometry::PointCloud;
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_io::{read_cloud, read_transform, write_ply};
use msreg_model::MsSvConvExtractor;
use msreg_viz::render::{RegistrationView, RenderConfig, render_registration, save_png};
use nalgebra::Isometry3;

use super::estimator_args::{MacArgs, Sc2Args};

/// 3DMatch's success thresholds (rotation, translation), which the demo must meet.
const SUCCESS_DEG_M: (f64, f64) = (15.0, 0.3);

/// Arguments of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Seed of the synthetic scene and of the pipeline.
    #[arg(long, default_value_t = 2021)]
    seed: u64,
    /// Where to write the clouds (default: target/demo under the repository).
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// The learned descriptor's model (default: the shipped general model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The robust estimator of both methods (default: TEASER for the learned descriptor,
    /// RANSAC for FPFH), with its defaults at each pair's voxel.
    #[arg(long, value_enum)]
    estimator: Option<EstimatorKind>,
    /// SC²-PCR parameters (used with `--estimator sc2`).
    #[command(flatten)]
    sc2: Sc2Args,
    /// MAC parameters (used with `--estimator mac`).
    #[command(flatten)]
    mac: MacArgs,
}

/// `kind` at `config`'s voxel with the SC²-PCR / MAC flags applied.
fn estimator(
    kind: EstimatorKind,
    config: &PipelineConfig,
    args: &DemoArgs,
) -> msreg::Result<AnyEstimator> {
    AnyEstimator::with_overrides(kind, config, &args.sc2.overrides(), &args.mac.overrides())
}

/// One registration method of the demo.
enum Method<'a> {
    /// FPFH + RANSAC (or `--estimator`) + ICP at the pair's base voxel.
    Fpfh,
    /// The learned descriptor + TEASER (0.1 m noise bound at 2.5 cm, scaled), on the model's
    /// grids, + ICP.
    Learned(&'a MsSvConvExtractor, &'a Path),
}

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let root = super::project_root();
    let out_dir = args.out_dir.clone().unwrap_or_else(|| root.join("target/demo"));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;

    let model = super::model_or_default(args.model.as_deref());
    let (extractor, _) = MsSvConvExtractor::from_file(&model)
        .with_context(|| format!("loading the demo's model {}", model.display()))?;
    let methods = [Method::Learned(&extractor, &model), Method::Fpfh];

    let pair = demo_pair(args.seed)?;
    println!(
        "synthetic indoor scene: two depth scans ({} and {} points), true relative rotation {:.1}°",
        pair.src.len(),
        pair.tgt.len(),
        pair.t_tgt_from_src.rotation.angle().to_degrees()
    );
    // (classical registered, learned registered, pairs): the exit status follows the
    // classical pipeline, the reference every release must keep; the learned results are
    // reported beside it, whatever the shipped model's quality (docs/MODELS.md).
    let mut tally = Tally::default();
    let mut register_each = |name: &str, clouds, t_gt: &Isometry3<f64>| -> anyhow::Result<()> {
        for method in &methods {
            let ok = register_and_report(name, clouds, t_gt, method, args, &out_dir)?;
            tally.add(method, ok);
        }
        Ok(())
    };
    register_each("synthetic", (&pair.src, &pair.tgt), &pair.t_tgt_from_src)?;

    let data = root.join("../shared/data/3dmatch");
    if data.is_dir() {
        let src = read_cloud(&data.join("7-scenes-redkitchen/cloud_bin_1.ply"))?;
        let tgt = read_cloud(&data.join("moved-pair/cloud_bin_0_moved.ply"))?;
        let gt = read_transform(&data.join("moved-pair/T_moved0_from_bin1.txt"))?;
        println!(
            "3DMatch redkitchen fragment 1 -> fragment 0 moved far away ({} and {} points), true rotation {:.1}°",
            src.len(),
            tgt.len(),
            gt.rotation.angle().to_degrees()
        );
        register_each("3dmatch-moved-pair", (&src, &tgt), &gt)?;
    } else {
        println!("({} not found: skipping the real 3DMatch pair)", data.display());
    }
    println!(
        "registered: fpfh {}/{}, msvconv {}/{} (model {})",
        tally.classical,
        tally.pairs,
        tally.learned,
        tally.pairs,
        model.display()
    );
    Ok(if tally.classical == tally.pairs { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// Registrations that met the thresholds, per method.
#[derive(Default)]
struct Tally {
    classical: usize,
    learned: usize,
    pairs: usize,
}

impl Tally {
    fn add(&mut self, method: &Method<'_>, ok: bool) {
        match method {
            Method::Fpfh => {
                self.pairs += 1;
                self.classical += usize::from(ok);
            }
            Method::Learned(..) => self.learned += usize::from(ok),
        }
    }
}

/// Registers with `method`, prints the errors, writes the clouds and the picture; whether the
/// registration met 3DMatch's thresholds.
fn register_and_report(
    name: &str,
    (src, tgt): (&PointCloud, &PointCloud),
    t_gt: &Isometry3<f64>,
    method: &Method<'_>,
    args: &DemoArgs,
    out_dir: &Path,
) -> anyhow::Result<bool> {
    let (outcome, config, label, file_stem) = match method {
        Method::Fpfh => {
            let config = PipelineConfig::for_base_voxel(0.025, args.seed);
            let kind = args.estimator.unwrap_or(EstimatorKind::Ransac);
            let pipeline = classical_with(&config, estimator(kind, &config, args)?)?;
            let outcome = pipeline.run(src, tgt, &config)?;
            (outcome, config, format!("fpfh + {kind} + icp"), name.to_owned())
        }
        Method::Learned(extractor, model) => {
            let finest_m = extractor.model().config().grid_sizes_m[0];
            let mut config = PipelineConfig::for_base_voxel(finest_m as f32, args.seed);
            config.describe_at = DescribeAt::BaseGrid;
            let kind = args.estimator.unwrap_or(EstimatorKind::Teaser);
            let estimator = estimator(kind, &config, args)?;
            let pipeline =
                learned_with(&config, (*extractor).clone(), model.to_path_buf(), estimator)?;
            let outcome = pipeline.run(src, tgt, &config)?;
            (outcome, config, format!("msvconv + {kind} + icp"), format!("{name}-msvconv"))
        }
    };
    report(name, &label, &file_stem, (src, tgt), t_gt, &outcome, &config, out_dir)
}

#[allow(clippy::too_many_arguments, reason = "a private reporting helper")]
fn report(
    name: &str,
    label: &str,
    file_stem: &str,
    (src, tgt): (&PointCloud, &PointCloud),
    t_gt: &Isometry3<f64>,
    outcome: &Outcome,
    config: &PipelineConfig,
    out_dir: &Path,
) -> anyhow::Result<bool> {
    let eval = evaluate(outcome, t_gt, config.inlier_distance_m());
    let ok = outcome.valid && eval.rre_deg < SUCCESS_DEG_M.0 && eval.rte_m < SUCCESS_DEG_M.1;
    // ICP can rescue a coarse estimate or hide a descriptor's weakness: show both.
    let before_icp = match outcome.refinement {
        Some(_) => format!(
            " (estimator alone {:.2}°, {:.3} m)",
            rotation_error_deg(&outcome.estimate.t_tgt_from_src, t_gt),
            translation_error_m(&outcome.estimate.t_tgt_from_src, t_gt)
        ),
        None => String::new(),
    };
    println!(
        "  {name}, {label:<22}: {} — rotation error {:.2}°, translation error {:.3} m{before_icp}, {} correspondences ({:.1} % correct), {} inliers, {:.2} s",
        if ok { "registered" } else { "FAILED" },
        eval.rre_deg,
        eval.rte_m,
        outcome.matches.len(),
        100.0 * eval.inlier_ratio,
        outcome.estimate.inliers.len(),
        outcome.timings.preprocess
            + outcome.timings.describe
            + outcome.timings.match_
            + outcome.timings.estimate
            + outcome.timings.refine,
    );
    let files = [
        (format!("{file_stem}_src.ply"), src.clone()),
        (format!("{file_stem}_tgt.ply"), tgt.clone()),
        (format!("{file_stem}_src_aligned.ply"), src.transformed(&outcome.t_tgt_from_src)),
    ];
    for (file, cloud) in &files {
        write_ply(&out_dir.join(file), cloud)?;
    }
    let view = RegistrationView {
        src,
        tgt,
        t_tgt_from_src_estimate: outcome.t_tgt_from_src,
        t_tgt_from_src_truth: Some(*t_gt),
        caption: vec![format!(
            "{name}: {label}, {} matches, {} inliers",
            outcome.matches.len(),
            outcome.estimate.inliers.len()
        )],
    };
    let png = out_dir.join(format!("{file_stem}.png"));
    save_png(&render_registration(&view, &RenderConfig::standard())?, &png)?;
    println!(
        "  wrote {}/{file_stem}_{{src,tgt,src_aligned}}.ply and {}",
        out_dir.display(),
        png.display()
    );
    Ok(ok)
}
