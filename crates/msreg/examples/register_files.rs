//! Registers two point cloud files (PLY, PCD, XYZ, …) and prints the transform.
//!
//! ```sh
//! cargo run --release -p msreg --example register_files -- SRC TGT [VOXEL_M]
//! ```
#![allow(clippy::print_stdout, reason = "an example prints its result")]

use std::path::Path;

use msreg::{EstimatorKind, Registration};
use msreg_io::read_cloud;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [src, tgt, rest @ ..] = args.as_slice() else {
        return Err("usage: register_files SRC TGT [VOXEL_M]".into());
    };
    let mut builder = Registration::builder().estimator(EstimatorKind::Teaser);
    if let Some(voxel_m) = rest.first() {
        builder = builder.voxel_m(voxel_m.parse()?);
    }
    let result =
        builder.build()?.register(&read_cloud(Path::new(src))?, &read_cloud(Path::new(tgt))?)?;
    println!(
        "{} at a {} m voxel{}: {} correspondences, {} inliers",
        if result.valid() { "registered" } else { "no transform found" },
        result.config.base_voxel_m,
        if result.voxel_from_data { " (chosen from the data)" } else { "" },
        result.outcome.matches.len(),
        result.outcome.estimate.inliers.len()
    );
    println!("T_tgt_from_src = {}", result.t_tgt_from_src().to_homogeneous());
    Ok(())
}
