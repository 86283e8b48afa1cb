//! `msreg simulate-scans MESH --out DIR`: turntable range scans of a mesh by the simulated
//! depth camera, written as `eval --dataset scans` reads them (one PLY per view in its
//! camera frame and `poses_world_from_scan.txt`), so that an object the user has only as a
//! mesh becomes a registration benchmark with exact poses (issue #20: the object validation
//! scans of docs/MODELS.md are the split's dragon meshes seen this way).

use clap::Args;
use msreg_geometry::PointCloud;
use msreg_geometry::synthetic::{DepthCamera, ObjectScene, turntable_scans};
use msreg_udge::sources::load_meshes;
use nalgebra::{Isometry3, UnitQuaternion};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `simulate-scans`.
#[derive(Debug, Args)]
pub struct SimulateScansArgs {
    /// The mesh (OFF, OBJ, PLY, optionally .gz).
    mesh: PathBuf,
    /// The folder to write `view_NNN.ply` and `poses_world_from_scan.txt` to.
    #[arg(long)]
    out: PathBuf,
    /// Views, taken in turn (consecutive views are the pairs `eval` registers).
    #[arg(long, default_value_t = 4)]
    views: usize,
    /// Turn of the object between consecutive views, degrees, about the mesh's z axis.
    #[arg(long, default_value_t = 45.0)]
    step_deg: f64,
    /// Size the object is scaled to (bounding-box diagonal), metres: 0.25 is the bunny's.
    #[arg(long, default_value_t = 0.25)]
    diagonal_m: f64,
    /// Height of the viewpoint above the object's middle, degrees.
    #[arg(long, default_value_t = 15.0)]
    elevation_deg: f64,
    /// Standard deviation of the range noise, metres (a laser range scanner's: 0.2 mm).
    #[arg(long, default_value_t = 0.0002)]
    noise_m: f64,
    /// Image width and height, pixels.
    #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [640, 480])]
    resolution: Vec<u32>,
    /// Seed of the range noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Horizontal field of view of the simulated scanner, degrees.
const FOV_DEG: f64 = 40.0;
/// The viewpoint's distance, in radii of the object's bounding sphere over the tangent of
/// half the vertical field of view: 1.2 leaves a margin round the object in the image.
const FRAMING: f64 = 1.2;

pub(crate) fn run(args: &SimulateScansArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.noise_m.is_finite() && args.noise_m >= 0.0,
        "--noise-m must be a non-negative length"
    );
    let [w, h] = args.resolution[..] else {
        anyhow::bail!("--resolution takes a width and a height");
    };
    let camera = DepthCamera {
        resolution: [w, h],
        horizontal_fov_deg: FOV_DEG,
        max_range_m: f64::INFINITY,
        range_noise_m: args.noise_m,
    };
    let mesh = load_meshes(std::slice::from_ref(&args.mesh))?.remove(0);
    let scene = ObjectScene::centred(mesh, args.diagonal_m, UnitQuaternion::identity())?;
    // The tangent of half the vertical field of view is the horizontal one's times h / w.
    let tan_half_vertical = (FOV_DEG.to_radians() / 2.0).tan() * f64::from(h) / f64::from(w.max(1));
    let distance_m = FRAMING * (args.diagonal_m / 2.0) / tan_half_vertical;
    let scans = turntable_scans(
        &scene,
        &camera,
        args.views,
        distance_m,
        args.elevation_deg,
        args.step_deg,
        args.seed,
    )?;
    let pose_file = write_posed_views(&args.out, scans.iter().map(|(scan, pose)| (scan, *pose)))?;
    println!("{}", pose_file.display());
    Ok(ExitCode::SUCCESS)
}

/// Writes `views` (each scan in its sensor frame, with `T_world_from_scan`) into `folder` as
/// `eval --dataset scans` reads them — `view_NNN.ply` in order and
/// `poses_world_from_scan.txt` — printing each file; returns the pose file's path.
pub(crate) fn write_posed_views<'a>(
    folder: &Path,
    views: impl IntoIterator<Item = (&'a PointCloud, Isometry3<f64>)>,
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(folder)?;
    let mut poses = Vec::new();
    for (k, (scan, t_world_from_scan)) in views.into_iter().enumerate() {
        let name = format!("view_{k:03}.ply");
        let path = folder.join(&name);
        msreg_io::write_ply(&path, scan)?;
        println!("{} ({} points)", path.display(), scan.len());
        poses.push((name, t_world_from_scan));
    }
    let pose_file = folder.join("poses_world_from_scan.txt");
    msreg_io::write_named_poses(&pose_file, &poses)?;
    // Each view is in its camera's frame: `eval --free-space` may read the sensors there.
    std::fs::write(folder.join(msreg_bench::datasets::scans::SENSORS_FILE), "origin\n")?;
    Ok(pose_file)
}
