//! `msreg simulate-rooms --out DIR`: pairs of distinct depth scans of procedural furnished
//! rooms by the simulated camera (the rooms and viewpoints of `train --simulated-rooms`, from
//! room seeds of one's own), written as `eval --dataset scans` reads them: one folder per
//! room with `view_000.ply` and `view_001.ply`, each in its sensor frame, and
//! `poses_world_from_scan.txt` (world = the first view's frame); `eval` registers view 1 onto
//! view 0, as it registers scan k + 1 onto scan k. Two sensors' samplings, range
//! noise and occlusion make the pair harder than a scan paired with itself, with the pose
//! exact: issue #22's low-overlap validation protocol (docs/RESULTS.md) crops them further.

use clap::Args;
use msreg_udge::sources::{SimulatedOptions, SimulatedScans, SupervisedConfig, load_meshes};
use nalgebra::Isometry3;
use std::path::PathBuf;
use std::process::ExitCode;

use super::simulate_scans::write_posed_views;

/// Arguments of `simulate-rooms`.
#[derive(Debug, Args)]
pub struct SimulateRoomsArgs {
    /// The folder to write `room-NNN/` folders to.
    #[arg(long)]
    out: PathBuf,
    /// Rooms, one pair of scans each.
    #[arg(long, default_value_t = 8)]
    rooms: usize,
    /// Room `i` is the procedural room of seed `room_seed + i`. Training runs use the seeds
    /// from their `--seed` (0 by default) up: the default keeps clear of them.
    #[arg(long, default_value_t = 1_000_000)]
    room_seed: u64,
    /// Meshes to furnish each room with (OFF, OBJ, PLY, optionally .gz), four per room; none
    /// keeps the procedural furniture only.
    #[arg(long, num_args = 1..)]
    meshes: Vec<PathBuf>,
    /// The pair's views are drawn again until more than this fraction of the first view's
    /// points has a point of the second within 5 cm under the true pose.
    #[arg(long, default_value_t = 0.5)]
    min_overlap: f64,
    /// Seed of the viewpoints and the range noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Depth frames fused into each view along a short camera path, as a 3DMatch fragment
    /// fuses a moving camera's frames (in the first frame's frame); 1: single frames.
    #[arg(long, default_value_t = 1)]
    frames: usize,
    /// The camera path of `--frames`, first frame to last, metres.
    #[arg(long, default_value_t = 0.5)]
    frame_path_m: f64,
}

pub(crate) fn run(args: &SimulateRoomsArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.rooms > 0, "--rooms must be at least 1");
    anyhow::ensure!(
        args.min_overlap >= 0.0 && args.min_overlap < 1.0,
        "--min-overlap must be in [0, 1)"
    );
    let mut config = SupervisedConfig::three_dmatch()?;
    config.min_overlap_ratio = args.min_overlap;
    let options = SimulatedOptions {
        meshes: load_meshes(&args.meshes)?,
        // Close views overlap more: 50 draws find a pair above a demanding minimum.
        max_attempts: 50,
        frames_per_view: args.frames,
        frame_path_m: args.frame_path_m,
        ..SimulatedOptions::kinect(args.rooms, args.room_seed)
    };
    let source = SimulatedScans::new(config, options)?;
    for index in 0..args.rooms {
        let pair = source.scans(index, args.seed)?;
        let views =
            [(&pair.src, Isometry3::identity()), (&pair.tgt, pair.t_tgt_from_src.inverse())];
        write_posed_views(&args.out.join(format!("room-{index:03}")), views)?;
    }
    Ok(ExitCode::SUCCESS)
}
