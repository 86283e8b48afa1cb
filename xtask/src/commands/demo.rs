//! `cargo xtask demo`: register an embedded synthetic scan pair, and the real 3DMatch pair
//! when `../shared/data` is present.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use msreg_bench::render::{RegistrationView, RenderConfig, render_registration, save_png};
use msreg_geometry::PointCloud;
use msreg_geometry::io::{read_cloud, read_transform, write_ply};
use msreg_geometry::synthetic::demo_pair;
use nalgebra::Isometry3;
use xtask::pipeline::{PipelineConfig, classical, evaluate};

/// 3DMatch's success thresholds (rotation, translation), which the demo must meet.
const SUCCESS_DEG_M: (f64, f64) = (15.0, 0.3);

/// Arguments of `demo`.
#[derive(Debug, Args)]
pub(crate) struct DemoArgs {
    /// Seed of the synthetic scene and of the pipeline.
    #[arg(long, default_value_t = 2021)]
    seed: u64,
    /// Where to write the clouds (default: target/demo under the repository).
    #[arg(long)]
    out_dir: Option<PathBuf>,
}

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let root = super::project_root();
    let out_dir = args.out_dir.clone().unwrap_or_else(|| root.join("target/demo"));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;

    let pair = demo_pair(args.seed)?;
    println!(
        "synthetic indoor scene: two depth scans ({} and {} points), true relative rotation {:.1}°",
        pair.src.len(),
        pair.tgt.len(),
        pair.t_tgt_from_src.rotation.angle().to_degrees()
    );
    let mut all_ok = register_and_report(
        "synthetic",
        &pair.src,
        &pair.tgt,
        &pair.t_tgt_from_src,
        0.025,
        args.seed,
        &out_dir,
    )?;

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
        all_ok &=
            register_and_report("3dmatch-moved-pair", &src, &tgt, &gt, 0.025, args.seed, &out_dir)?;
    } else {
        println!("({} not found: skipping the real 3DMatch pair)", data.display());
    }
    Ok(if all_ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

#[allow(clippy::too_many_arguments, reason = "a private reporting helper")]
fn register_and_report(
    name: &str,
    src: &PointCloud,
    tgt: &PointCloud,
    t_gt: &Isometry3<f64>,
    base_voxel_m: f32,
    seed: u64,
    out_dir: &Path,
) -> anyhow::Result<bool> {
    let config = PipelineConfig::for_base_voxel(base_voxel_m, seed);
    let outcome = classical(&config)?.run(src, tgt, &config)?;
    let eval = evaluate(&outcome, t_gt, config.inlier_distance_m());
    let ok = outcome.valid && eval.rre_deg < SUCCESS_DEG_M.0 && eval.rte_m < SUCCESS_DEG_M.1;
    println!(
        "  {name}: {} — rotation error {:.2}°, translation error {:.3} m, {} correspondences ({:.1} % correct), {} inliers, {:.2} s",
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
        (format!("{name}_src.ply"), src.clone()),
        (format!("{name}_tgt.ply"), tgt.clone()),
        (format!("{name}_src_aligned.ply"), src.transformed(&outcome.t_tgt_from_src)),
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
            "{name}: fpfh + ransac + icp, {} matches, {} inliers",
            outcome.matches.len(),
            outcome.estimate.inliers.len()
        )],
    };
    let png = out_dir.join(format!("{name}.png"));
    save_png(&render_registration(&view, &RenderConfig::standard())?, &png)?;
    println!(
        "  wrote {}/{name}_{{src,tgt,src_aligned}}.ply and {}",
        out_dir.display(),
        png.display()
    );
    Ok(ok)
}
