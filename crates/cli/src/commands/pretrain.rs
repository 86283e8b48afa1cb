//! `cargo xtask pretrain --config configs/pretrain/<name>.toml --out FILE`: supervised
//! pre-training of MS-SVConv on synthetic shapes only (exact correspondences from UDGE pairs
//! of procedural shapes; no pose of any real dataset), with every setting of the run in one
//! reviewed TOML file. Resumable: `--resume` continues the checkpoint bit for bit.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use serde::Deserialize;

use super::PresetArg;
use super::train::{self, TrainArgs};

/// Arguments of `pretrain`.
#[derive(Debug, Args)]
pub struct PretrainArgs {
    /// The run's configuration (configs/pretrain/*.toml).
    #[arg(long)]
    config: PathBuf,
    /// The trained model file.
    #[arg(long)]
    out: PathBuf,
    /// Checkpoint file (default: OUT with `.ckpt` appended).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Continue the run saved in the checkpoint.
    #[arg(long)]
    resume: bool,
    /// Override the configuration's total steps (e.g. to extend a finished run).
    #[arg(long)]
    steps: Option<u64>,
}

/// A pre-training run: `configs/pretrain/<name>.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PretrainConfig {
    /// The model configuration, relative to this file.
    pub(crate) model: PathBuf,
    /// Procedural shapes generated (the last `val_pairs` are held out).
    #[serde(default = "default_shapes")]
    pub(crate) shapes: usize,
    /// Optimiser steps.
    pub(crate) steps: u64,
    /// Pairs per step.
    #[serde(default = "default_batch")]
    pub(crate) batch: usize,
    /// Initial learning rate (the reference's 0.1 when absent).
    pub(crate) lr: Option<f64>,
    /// Steps per epoch of the learning-rate decay (default: shapes / batch).
    pub(crate) steps_per_epoch: Option<usize>,
    /// Seed of the shapes and of the run.
    #[serde(default)]
    pub(crate) seed: u64,
    /// Held-out validation pairs.
    #[serde(default = "default_val_pairs")]
    pub(crate) val_pairs: usize,
    /// Validation period, steps.
    #[serde(default = "default_validate_every")]
    pub(crate) validate_every: u64,
    /// Checkpoint period, steps.
    #[serde(default = "default_checkpoint_every")]
    pub(crate) checkpoint_every: u64,
}

fn default_shapes() -> usize {
    500
}
fn default_batch() -> usize {
    4
}
fn default_val_pairs() -> usize {
    8
}
fn default_validate_every() -> u64 {
    250
}
fn default_checkpoint_every() -> u64 {
    50
}

impl PretrainConfig {
    /// Reads `path`, resolving `model` against the file's folder.
    pub(crate) fn from_toml_file(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut config: Self =
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        if config.model.is_relative() {
            config.model = path.parent().unwrap_or(Path::new(".")).join(&config.model);
        }
        anyhow::ensure!(
            config.model.is_file(),
            "model configuration {} not found",
            config.model.display()
        );
        Ok(config)
    }
}

/// `OUT.ckpt`: next to the model, so an interrupted run is found where its output will be.
pub(crate) fn default_checkpoint(out: &Path) -> PathBuf {
    let mut name = out.as_os_str().to_owned();
    name.push(".ckpt");
    PathBuf::from(name)
}

pub(crate) fn run(args: &PretrainArgs) -> anyhow::Result<ExitCode> {
    let c = PretrainConfig::from_toml_file(&args.config)?;
    let checkpoint = args.checkpoint.clone().unwrap_or_else(|| default_checkpoint(&args.out));
    train::run(&TrainArgs {
        config: (!args.resume).then(|| c.model.clone()),
        init: None,
        grids_m: Vec::new(),
        fpfh_input: false,
        fpfh_skip: false,
        fpfh_interpolate: false,
        fpfh_gate_bound: None,
        simulated_meshes: Vec::new(),
        simulated_laser: 0.0,
        simulated_objects: 0.0,
        resume: args.resume,
        scans: Vec::new(),
        preset: PresetArg::Modelnet,
        pairs_config: None,
        shapes: c.shapes,
        simulated_rooms: 0,
        steps: args.steps.unwrap_or(c.steps),
        batch: c.batch,
        lr: c.lr,
        steps_per_epoch: c.steps_per_epoch,
        seed: c.seed,
        val_pairs: c.val_pairs,
        validate_every: c.validate_every,
        checkpoint: Some(checkpoint),
        checkpoint_every: c.checkpoint_every,
        out: args.out.clone(),
        minutes: None,
        split: None,
        data_root: PathBuf::from("../shared/data"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_pretrain_config_parses_and_names_a_model_config() {
        let dir = super::super::project_root().join("configs/pretrain");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let c = PretrainConfig::from_toml_file(&path).unwrap();
            msreg_model::ModelConfig::from_toml_file(&c.model).unwrap();
            assert!(c.steps > 0 && c.batch > 0 && c.shapes > c.val_pairs, "{}", path.display());
            n += 1;
        }
        assert!(n > 0, "no config in {}", dir.display());
    }

    #[test]
    fn unknown_keys_are_errors() {
        let dir = std::env::temp_dir().join(format!("msreg-pretrain-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("m.toml"), "name = \"m\"\n").unwrap();
        std::fs::write(dir.join("a.toml"), "model = \"m.toml\"\nsteps = 3\nstep = 4\n").unwrap();
        let e = PretrainConfig::from_toml_file(&dir.join("a.toml")).unwrap_err();
        assert!(format!("{e:#}").contains("step"), "{e:#}");
        std::fs::write(dir.join("b.toml"), "model = \"m.toml\"\nsteps = 3\n").unwrap();
        let c = PretrainConfig::from_toml_file(&dir.join("b.toml")).unwrap();
        assert_eq!((c.model, c.batch, c.shapes), (dir.join("m.toml"), 4, 500));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
