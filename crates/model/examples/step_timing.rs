//! Times the phases of one training step on a synthetic room scan (a development aid:
//! `cargo run --release -p msreg-model --example step_timing -- VOXEL_M WIDTH`).
#![allow(clippy::unwrap_used, clippy::print_stdout, reason = "a development aid")]

use std::time::Instant;

use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_model::ModelConfig;
use msreg_model::trainer::{TrainConfig, Trainer};

fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (voxel, width) =
        (args.first().copied().unwrap_or(0.1), args.get(1).copied().unwrap_or(0.25));
    let cloud = voxelize(&demo_pair(3).unwrap().tgt, voxel as f32, VoxelMode::Representative)
        .unwrap()
        .cloud;
    let config = ModelConfig {
        name: "t".into(),
        grid_sizes_m: vec![0.08, 0.16],
        shared_weights: true,
        width,
        descriptor_dim: 32,
        fpfh_input: None,
    };
    let trainer = Trainer::new(&config, TrainConfig::from_scratch(1, 0)).unwrap();
    let model = trainer.model();
    for _ in 0..3 {
        let t = Instant::now();
        let f = model.forward_t(&[cloud.positions()], true).unwrap();
        let fwd = t.elapsed();
        let t = Instant::now();
        let loss = f.sum_all().unwrap();
        let _g = loss.backward().unwrap();
        let bwd = t.elapsed();
        let t = Instant::now();
        let _e = model.forward_t(&[cloud.positions()], false).unwrap();
        let eval = t.elapsed();
        println!("{} points: train fwd {fwd:?}, bwd {bwd:?}, eval fwd {eval:?}", cloud.len());
    }
}
