//! `cargo xtask udge --model IN --scans PATH... --preset P --out OUT`: unsupervised transfer
//! (UDGE) of a trained model to the user's own scans, which need no pose: pairs are cut from
//! single scans with exactly known correspondences. The reference fine-tuning schedule (lr
//! 1e-3, γ 0.999 per epoch); resumable with `--resume`, bit for bit.
//!
//! `--scans` takes cloud files, folders (searched recursively for cloud files and for RGB-D
//! depth frames), and glob patterns (`'data/3dmatch/**/cloud_bin_*.ply'`, quoted so that the
//! shell leaves them to us). Depth frames are back-projected once into `--frames-dir` as PLY
//! files, so that the pair source reads them like any scan.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use msreg_bench::datasets::rgbd::{DepthFrame, Intrinsics, TUM_DEPTH_UNITS_PER_M, read_intrinsics};
use msreg_bench::splits::frame_stem;
use msreg_io::{Format, write_ply};

use super::PresetArg;
use super::pretrain::default_checkpoint;
use super::train::{self, TrainArgs};

/// Arguments of `udge`.
#[derive(Debug, Args)]
pub struct UdgeArgs {
    /// The model to transfer (a pre-trained model file).
    #[arg(long)]
    model: PathBuf,
    /// Unlabelled scans: files, folders (recursive) or glob patterns.
    #[arg(long, num_args = 1.., required = true)]
    scans: Vec<String>,
    /// The target domain's UDGE preset.
    #[arg(long, value_enum)]
    preset: PresetArg,
    /// A UDGE configuration file (the schema of configs/udge/*.toml, e.g.
    /// configs/udge/turntable.toml) replacing the preset's pair generation; `--preset` still
    /// decides how scans are rescaled (objects to the unit sphere with `modelnet`).
    #[arg(long)]
    pairs_config: Option<PathBuf>,
    /// The network's grids in the scans' units after the preset's rescaling (finest first),
    /// replacing the model file's: e.g. a finer grid for scans denser than the pre-training
    /// data (the transferred file keeps them).
    #[arg(long = "grids-m", num_args = 1.., conflicts_with = "resume")]
    grids_m: Vec<f64>,
    /// Give the network rotation-invariant FPFH inputs at its fusion MLP (docs/model.md),
    /// starting from `--model`'s weights with the new inputs' weights at zero.
    #[arg(long, conflicts_with = "resume")]
    fpfh_input: bool,
    /// With `--fpfh-input`: also carry the histogram to the output, the learned branch
    /// gated from zero (docs/model.md), so the network starts by describing with FPFH.
    #[arg(long, requires = "fpfh_input")]
    fpfh_skip: bool,
    /// With `--fpfh-input`: blend each point's input from its 4 nearest FPFH voxels instead
    /// of sharing its voxel's (docs/model.md).
    #[arg(long, requires = "fpfh_input")]
    fpfh_interpolate: bool,
    /// With `--fpfh-skip`: bound the learned branch's weight to (−B, B), so that it refines
    /// the histogram but never outweighs it (docs/model.md).
    #[arg(long, value_name = "B", requires = "fpfh_skip")]
    fpfh_gate_bound: Option<f64>,
    /// The transferred model file.
    #[arg(long)]
    out: PathBuf,
    /// Optimiser steps.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Pairs per step.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Initial learning rate (the reference fine-tuning's 1e-3 when absent).
    #[arg(long)]
    lr: Option<f64>,
    /// Steps per epoch of the learning-rate decay (default: scans / batch).
    #[arg(long)]
    steps_per_epoch: Option<usize>,
    /// Seed of the run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Held-out validation pairs (cut from the last scans, which training then never sees;
    /// 0 trains on every scan).
    #[arg(long, default_value_t = 1)]
    val_pairs: usize,
    /// Validation period, steps.
    #[arg(long, default_value_t = 250)]
    validate_every: u64,
    /// Checkpoint file (default: OUT with `.ckpt` appended).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Checkpoint period, steps.
    #[arg(long, default_value_t = 50)]
    checkpoint_every: u64,
    /// Continue the run saved in the checkpoint.
    #[arg(long)]
    resume: bool,
    /// As many procedural rooms again, each pair two simulated depth scans of one room with
    /// exact positives, trained on beside the scans.
    #[arg(long, default_value_t = 0)]
    simulated_rooms: usize,
    /// With `--simulated-rooms`: mesh files placed in the rooms as objects, 4 per room.
    #[arg(long, num_args = 1..)]
    simulated_meshes: Vec<PathBuf>,
    /// With `--simulated-rooms`: the fraction of room pairs seen by a simulated 16-beam
    /// laser scanner instead of the depth camera.
    #[arg(long, default_value_t = 0.0)]
    simulated_laser: f64,
    /// With `--simulated-meshes`: the fraction of simulated pairs that see one mesh alone,
    /// as a turntable scanner sees an object.
    #[arg(long, default_value_t = 0.0)]
    simulated_objects: f64,
    /// A time budget, minutes: stop at the first step after it and write the model (the
    /// checkpoint resumes the run).
    #[arg(long)]
    minutes: Option<f64>,
    /// A split file (configs/splits/*.toml, patterns relative to --data-root): refuse to
    /// start when a scan or mesh the run would read is outside its `train` and `validation`
    /// groups.
    #[arg(long)]
    split: Option<PathBuf>,
    /// The folder --split's patterns are relative to.
    #[arg(long, default_value = "../shared/data")]
    data_root: PathBuf,
    /// Where back-projected depth frames are written.
    #[arg(long, default_value = "target/udge/frames")]
    frames_dir: PathBuf,
}

pub(crate) fn run(args: &UdgeArgs) -> anyhow::Result<ExitCode> {
    // Checked on the user's paths, before depth frames are back-projected under other names.
    if let Some(split) = &args.split {
        let mut inputs = Vec::new();
        for arg in &args.scans {
            if is_glob(arg) {
                inputs.extend(glob::glob(arg)?.filter_map(Result::ok));
            } else {
                inputs.push(PathBuf::from(arg));
            }
        }
        train::check_training_inputs(split, &args.data_root, &inputs, &args.simulated_meshes)?;
    }
    let scans = collect_scans(&args.scans, &args.frames_dir)?;
    anyhow::ensure!(!scans.is_empty(), "no scan found in {}", args.scans.join(" "));
    check_readable(&scans)?;
    eprintln!("{} unlabelled scans", scans.len());
    let checkpoint = args.checkpoint.clone().unwrap_or_else(|| default_checkpoint(&args.out));
    train::run(&TrainArgs {
        config: None,
        init: (!args.resume).then(|| args.model.clone()),
        grids_m: args.grids_m.clone(),
        fpfh_input: args.fpfh_input,
        fpfh_skip: args.fpfh_skip,
        fpfh_interpolate: args.fpfh_interpolate,
        fpfh_gate_bound: args.fpfh_gate_bound,
        resume: args.resume,
        scans,
        preset: args.preset,
        pairs_config: args.pairs_config.clone(),
        shapes: 0,
        simulated_rooms: args.simulated_rooms,
        simulated_meshes: args.simulated_meshes.clone(),
        simulated_laser: args.simulated_laser,
        simulated_objects: args.simulated_objects,
        steps: args.steps,
        batch: args.batch,
        lr: args.lr,
        steps_per_epoch: args.steps_per_epoch,
        seed: args.seed,
        val_pairs: args.val_pairs,
        validate_every: args.validate_every,
        checkpoint: Some(checkpoint),
        checkpoint_every: args.checkpoint_every,
        out: args.out.clone(),
        minutes: args.minutes,
        split: None,
        data_root: args.data_root.clone(),
    })
}

/// Reads every scan once, so that a file that is not a cloud (a `.csv` list beside the
/// scans) fails now, with its name, rather than hours into training.
fn check_readable(scans: &[PathBuf]) -> anyhow::Result<()> {
    use rayon::prelude::*;
    let bad: Vec<String> = scans
        .par_iter()
        .filter_map(|p| match msreg_io::read_cloud(p) {
            Ok(c) if !c.is_empty() => None,
            Ok(_) => Some(format!("{}: no point", p.display())),
            Err(e) => Some(format!("{e}")),
        })
        .collect();
    anyhow::ensure!(
        bad.is_empty(),
        "{} of the scans cannot be used (narrow --scans, e.g. with a glob):\n  {}",
        bad.len(),
        bad.join("\n  ")
    );
    Ok(())
}

fn is_glob(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// Every scan file the arguments name, sorted and without repeats; depth frames are
/// back-projected into `frames_dir` first.
pub(crate) fn collect_scans(args: &[String], frames_dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for arg in args {
        if is_glob(arg) {
            let mut matched = 0;
            for entry in glob::glob(arg).with_context(|| format!("pattern {arg}"))? {
                let path = entry?;
                if path.is_file() && Format::from_path(&path).is_some() {
                    files.push(path);
                    matched += 1;
                }
            }
            anyhow::ensure!(matched > 0, "{arg} matches no point-cloud file");
        } else {
            let path = Path::new(arg);
            anyhow::ensure!(path.exists(), "{arg} does not exist");
            walk(path, frames_dir, &mut files)?;
        }
    }
    files.sort();
    files.dedup();
    Ok(files)
}

fn walk(path: &Path, frames_dir: &Path, files: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    if path.is_file() {
        if Format::from_path(path).is_some() {
            files.push(path.to_path_buf());
        } else if let Some(frame) = loose_depth_frame(path) {
            files.push(back_project(&frame, path, frames_dir)?);
        }
        return Ok(());
    }
    if path.join("depth").is_dir() {
        let (intrinsics, depth_units_per_m) = read_intrinsics(&path.join("intrinsics.txt"))?;
        let mut pngs: Vec<PathBuf> = std::fs::read_dir(path.join("depth"))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
            .collect();
        pngs.sort();
        for png in pngs {
            let frame = DepthFrame { png: png.clone(), intrinsics, depth_units_per_m };
            files.push(back_project(&frame, &png, frames_dir)?);
        }
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("listing {}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| !p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.')))
        .collect();
    entries.sort();
    for entry in entries {
        walk(&entry, frames_dir, files)?;
    }
    Ok(())
}

/// A lone TUM depth image (`*depth*.png`, 5000 units per metre, the ROS default camera).
fn loose_depth_frame(path: &Path) -> Option<DepthFrame> {
    let name = path.file_name()?.to_str()?.to_ascii_lowercase();
    (name.contains("depth") && name.ends_with(".png")).then(|| DepthFrame {
        png: path.to_path_buf(),
        intrinsics: Intrinsics::ros_default(),
        depth_units_per_m: TUM_DEPTH_UNITS_PER_M,
    })
}

/// Writes the frame's points as `frames_dir/<parent folders>-<stem>.ply` (once) and returns
/// the file.
fn back_project(frame: &DepthFrame, png: &Path, frames_dir: &Path) -> anyhow::Result<PathBuf> {
    // The name `eval` recognises in a model's training list (msreg_bench::splits).
    let out = frames_dir.join(format!("{}.ply", frame_stem(png)));
    if !out.is_file() {
        let cloud = frame.back_project()?;
        std::fs::create_dir_all(frames_dir)
            .with_context(|| format!("creating {}", frames_dir.display()))?;
        write_ply(&out, &cloud).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use msreg_geometry::PointCloud;
    use nalgebra::Point3;

    use super::*;

    fn depth_png(path: &Path, value: u16) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(4, 3, image::Luma([value]))
            .save(path)
            .unwrap();
    }

    #[test]
    fn scans_come_from_files_folders_depth_frames_and_globs() {
        let dir = std::env::temp_dir().join(format!("msreg-udge-scans-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let data = dir.join("data");
        let cloud = PointCloud::new(vec![Point3::new(0.0, 0.0, 1.0); 3]);
        std::fs::create_dir_all(data.join("scene")).unwrap();
        write_ply(&data.join("scene/cloud_bin_0.ply"), &cloud).unwrap();
        write_ply(&data.join("scene/other.ply"), &cloud).unwrap();
        std::fs::write(data.join("scene/gt.log"), "not a cloud").unwrap();
        depth_png(&data.join("seq/depth/00000.png"), 1000);
        std::fs::write(
            data.join("seq/intrinsics.txt"),
            "fx 2\nfy 2\ncx 1.5\ncy 1\ndepth_scale 1000\n",
        )
        .unwrap();
        depth_png(&data.join("loose/TUM_depth.png"), 10_000);
        let frames = dir.join("frames");

        let all = collect_scans(&[data.to_string_lossy().into_owned()], &frames).unwrap();
        let names: Vec<String> =
            all.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            ["cloud_bin_0.ply", "other.ply", "data-loose-TUM_depth.ply", "seq-depth-00000.ply"]
        );
        // The Redwood frame at 1000 units per metre lies at 1 m, the TUM one (5000) at 2 m.
        let z = |name: &str| msreg_io::read_cloud(&frames.join(name)).unwrap().positions()[0].z;
        assert_eq!((z("seq-depth-00000.ply"), z("data-loose-TUM_depth.ply")), (1.0, 2.0));

        let pattern = format!("{}/**/cloud_bin_*.ply", data.display());
        let globbed = collect_scans(&[pattern.clone(), pattern], &frames).unwrap();
        assert_eq!(globbed, [data.join("scene/cloud_bin_0.ply")], "matched once");
        assert!(collect_scans(&[format!("{}/*.xyz", data.display())], &frames).is_err());
        assert!(
            collect_scans(&[dir.join("absent").to_string_lossy().into_owned()], &frames).is_err()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
