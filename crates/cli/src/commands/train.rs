//! `cargo xtask train`: train MS-SVConv on UDGE pairs from the user's own scans or on
//! synthetic shapes, with a progress bar, held-out validation, atomic checkpoints, `--resume`
//! and a clean stop on Ctrl-C (the last checkpoint is kept and the run can be resumed).

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Args;
use msreg_bench::splits::{Split, SplitGroup};
use msreg_geometry::ports::{PairSource, TrainingPair};
use msreg_model::trainer::{TrainConfig, TrainEvent, Trainer};
use msreg_model::{FpfhInput, ModelConfig};
use msreg_udge::presets::UdgeConfig;
use msreg_udge::sources::{
    Concat, ScanOptions, SensorPosition, ShapeOptions, SimulatedOptions, SimulatedScans,
    SupervisedConfig, SyntheticShapes, UnlabelledScans, load_meshes,
};

use super::PresetArg;

/// Arguments of `train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Model configuration (TOML under configs/model/) for a model trained from scratch.
    #[arg(long, conflicts_with_all = ["init", "resume"])]
    pub(crate) config: Option<PathBuf>,
    /// Start from this model file (fine-tuning, e.g. UDGE transfer).
    #[arg(long, conflicts_with = "resume")]
    pub(crate) init: Option<PathBuf>,
    /// With `--init`: the network's grids in the training data's units (finest first),
    /// replacing the model file's, e.g. a finer grid for scans denser than the data it was
    /// trained on; one grid per head.
    #[arg(long = "grids-m", num_args = 1..)]
    pub(crate) grids_m: Vec<f64>,
    /// With `--init`: give the network rotation-invariant FPFH inputs at its fusion MLP
    /// (docs/model.md), the new inputs' weights starting at zero.
    #[arg(long, requires = "init")]
    pub(crate) fpfh_input: bool,
    /// With `--fpfh-input`: also carry the histogram to the output, the learned branch
    /// gated from zero (docs/model.md), so the network starts by describing with FPFH.
    #[arg(long)]
    pub(crate) fpfh_skip: bool,
    /// With `--fpfh-input`: blend each point's input from its 4 nearest FPFH voxels instead
    /// of sharing its voxel's (docs/model.md).
    #[arg(long)]
    pub(crate) fpfh_interpolate: bool,
    /// With `--fpfh-skip`: bound the learned branch's weight to (−B, B), so that it refines
    /// the histogram but never outweighs it (docs/model.md).
    #[arg(long, value_name = "B")]
    pub(crate) fpfh_gate_bound: Option<f64>,
    /// Continue the run saved in `--checkpoint`.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Unlabelled scans, as folders (their cloud files) or files (UDGE pairs, no poses
    /// needed); without any, synthetic procedural shapes are used.
    #[arg(long, num_args = 1..)]
    pub(crate) scans: Vec<PathBuf>,
    /// UDGE preset of the pair generation.
    #[arg(long, value_enum, default_value_t = PresetArg::ThreeDMatch)]
    pub(crate) preset: PresetArg,
    /// A UDGE configuration file (the schema of configs/udge/*.toml) that replaces the
    /// preset's pair generation; the preset still decides how scans are rescaled.
    #[arg(long)]
    pub(crate) pairs_config: Option<PathBuf>,
    /// With `--scans`: as many procedural rooms again, each pair two simulated depth scans of
    /// one room from viewpoints drawn per pair, with exact positives (the pair rules of
    /// configs/udge/3dmatch-supervised.toml), trained on before the scans' pairs.
    #[arg(long, default_value_t = 0)]
    pub(crate) simulated_rooms: usize,
    /// With `--simulated-rooms`: mesh files (OFF, OBJ, PLY) placed in the rooms as objects,
    /// 4 per room, e.g. the training side's `../shared/data/meshes/modelnet/*.off`.
    #[arg(long, num_args = 1..)]
    pub(crate) simulated_meshes: Vec<PathBuf>,
    /// With `--simulated-rooms`: the fraction of room pairs seen by a simulated 16-beam
    /// laser scanner instead of the depth camera.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) simulated_laser: f64,
    /// With `--simulated-meshes`: the fraction of simulated pairs that see one mesh alone (no
    /// room) from two viewpoints up to 90° apart about it, as a turntable scanner sees an
    /// object, sized 60–130 cells of the 2.5 cm grid as a scanned object is of its own grid.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) simulated_objects: f64,
    /// Procedural shapes (with `--preset modelnet` and no `--scans`).
    #[arg(long, default_value_t = 500)]
    pub(crate) shapes: usize,
    /// Total optimiser steps.
    #[arg(long)]
    pub(crate) steps: u64,
    /// Pairs per step.
    #[arg(long, default_value_t = 4)]
    pub(crate) batch: usize,
    /// Initial learning rate (default: 0.1 from scratch, 1e-3 fine-tuning).
    #[arg(long)]
    pub(crate) lr: Option<f64>,
    /// Steps per epoch of the learning-rate schedule (default: the source's length / batch).
    #[arg(long)]
    pub(crate) steps_per_epoch: Option<usize>,
    /// Seed of the run.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Pairs held out for validation (taken from the end of the source, never trained on).
    #[arg(long, default_value_t = 2)]
    pub(crate) val_pairs: usize,
    /// Validate every N steps (and at the end).
    #[arg(long, default_value_t = 100)]
    pub(crate) validate_every: u64,
    /// Checkpoint file, rewritten atomically every `--checkpoint-every` steps, at the end and
    /// on Ctrl-C.
    #[arg(long)]
    pub(crate) checkpoint: Option<PathBuf>,
    /// Checkpoint period in steps.
    #[arg(long, default_value_t = 50)]
    pub(crate) checkpoint_every: u64,
    /// The trained model file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// A time budget, minutes: training stops at the first step after it and writes the
    /// model as if `--steps` had been reached (the checkpoint resumes it).
    #[arg(long)]
    pub(crate) minutes: Option<f64>,
    /// A split file (configs/splits/*.toml, its patterns relative to --data-root): refuse
    /// to start when a scan or mesh the run would read is outside its `train` and
    /// `validation` groups (held-out discipline, enforced before a step is taken).
    #[arg(long)]
    pub(crate) split: Option<PathBuf>,
    /// The folder --split's patterns are relative to.
    #[arg(long, default_value = "../shared/data")]
    pub(crate) data_root: PathBuf,
}

/// Refuses a training run's inputs against the split: `scans` (files, or folders: every
/// file under them that the split names) outside its `train` and `validation` groups (a run
/// validates on the latter), and `meshes` outside `train` (simulated scenes are trained on
/// whole, never held back), or a file the split does not name at all.
///
/// # Errors
/// Naming the first such input and its group.
pub(crate) fn check_training_inputs(
    split: &Path,
    data_root: &Path,
    scans: &[PathBuf],
    meshes: &[PathBuf],
) -> anyhow::Result<()> {
    let split = Split::load(split, data_root)?;
    let scan_groups = [SplitGroup::Train, SplitGroup::Validation];
    let mesh_groups = [SplitGroup::Train];
    let inputs = scans.iter().map(|p| (p, &scan_groups[..], "train and validation scans"));
    let inputs = inputs.chain(meshes.iter().map(|p| (p, &mesh_groups[..], "train meshes")));
    for (input, groups, reads) in inputs {
        if input.is_dir() {
            let pattern = input.join("**").join("*");
            let mut named = 0;
            for file in glob::glob(&pattern.to_string_lossy())?.filter_map(Result::ok) {
                // Files the split does not name (licences, pose files) are not scans.
                let Some(group) = split.group_of(&file) else { continue };
                named += 1;
                anyhow::ensure!(
                    groups.contains(&group),
                    "{} is in split {}'s `{}` group: a training run reads {reads} only",
                    file.display(),
                    split.name,
                    group.name()
                );
            }
            anyhow::ensure!(
                named > 0,
                "split {} names no file under {}",
                split.name,
                input.display()
            );
        } else {
            let group = split.group_of(input);
            anyhow::ensure!(
                group.is_some_and(|g| groups.contains(&g)),
                "{} is {}: a training run reads split {}'s {reads} only",
                input.display(),
                group.map_or_else(
                    || "not in the split".to_owned(),
                    |g| format!("in its `{}` group", g.name())
                ),
                split.name
            );
        }
    }
    Ok(())
}

/// The first `len - held_out` pairs of a source: what training sees.
struct Training<'a, S>(&'a S, usize);

impl<S: PairSource> PairSource for Training<'_, S> {
    type Error = S::Error;
    fn len(&self) -> usize {
        self.1
    }
    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair, Self::Error> {
        self.0.pair(index, seed)
    }
}

pub(crate) fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    if let Some(split) = &args.split {
        check_training_inputs(split, &args.data_root, &args.scans, &args.simulated_meshes)?;
    }
    anyhow::ensure!(
        args.grids_m.is_empty() || args.init.is_some(),
        "--grids-m replaces the grids of the --init model: give --init MODEL with it"
    );
    let udge = match &args.pairs_config {
        Some(path) => UdgeConfig::load(path)?,
        None => UdgeConfig::preset(args.preset.preset())?,
    };
    let pairs = udge.name.clone();
    let mut data = Vec::new();
    anyhow::ensure!(
        args.simulated_rooms == 0 || !args.scans.is_empty(),
        "--simulated-rooms adds rooms to the pairs of --scans: give --scans too"
    );
    anyhow::ensure!(
        args.fpfh_skip || args.fpfh_gate_bound.is_none(),
        "--fpfh-gate-bound bounds the gate of --fpfh-skip: give --fpfh-skip too"
    );
    anyhow::ensure!(
        args.fpfh_input || !(args.fpfh_skip || args.fpfh_interpolate),
        "--fpfh-skip and --fpfh-interpolate shape the FPFH input: give --fpfh-input too"
    );
    anyhow::ensure!(
        args.simulated_rooms > 0
            || (args.simulated_meshes.is_empty()
                && args.simulated_laser == 0.0
                && args.simulated_objects == 0.0),
        "--simulated-meshes, --simulated-laser and --simulated-objects furnish and scan the \
         simulated rooms: give --simulated-rooms N too"
    );
    anyhow::ensure!(
        args.simulated_objects == 0.0 || !args.simulated_meshes.is_empty(),
        "--simulated-objects scans the meshes of --simulated-meshes alone: give them too"
    );
    if args.scans.is_empty() {
        let options = ShapeOptions {
            points_per_shape: 10_000,
            procedural_shapes: args.shapes,
            indoor_scenes: 0,
            cache_shapes: 64,
            shape_seed: args.seed,
        };
        data.push(format!("{} procedural shapes ({pairs} pairs)", args.shapes));
        train_on(&SyntheticShapes::new(udge, options)?, args, data, &pairs)
    } else {
        let mut files = Vec::new();
        for path in &args.scans {
            if path.is_file() {
                files.push(path.clone());
            } else {
                let source = UnlabelledScans::from_dir(path, udge.clone(), scan_options(args))?;
                files.extend(source.files().iter().cloned());
            }
            data.push(path.display().to_string());
        }
        let source = UnlabelledScans::from_files(files, udge, scan_options(args))?;
        if args.simulated_rooms == 0 {
            return train_on(&source, args, data, &pairs);
        }
        let rooms = SimulatedOptions {
            meshes: load_meshes(&args.simulated_meshes)?,
            laser_fraction: args.simulated_laser,
            object_fraction: args.simulated_objects,
            ..SimulatedOptions::kinect(args.simulated_rooms, args.seed)
        };
        data.insert(0, format!("{} simulated rooms (seed {})", args.simulated_rooms, args.seed));
        data.extend(args.simulated_meshes.iter().map(|m| m.display().to_string()));
        let simulated = SimulatedScans::new(SupervisedConfig::three_dmatch()?, rooms)?;
        // What the rooms hold is part of the pair generation a resumed run must repeat; a
        // run without objects or laser keeps the name it had before they existed.
        let mut pairs = format!("{pairs} + simulated-rooms");
        if !args.simulated_meshes.is_empty() {
            pairs.push_str(&format!(" with {} meshes", args.simulated_meshes.len()));
        }
        if args.simulated_laser > 0.0 {
            pairs.push_str(&format!(" + laser {}", args.simulated_laser));
        }
        if args.simulated_objects > 0.0 {
            pairs.push_str(&format!(" + objects {}", args.simulated_objects));
        }
        train_on(&Concat { first: simulated, second: source }, args, data, &pairs)
    }
}

fn scan_options(args: &TrainArgs) -> ScanOptions {
    let normalization = args.preset.normalization();
    ScanOptions { sensor: SensorPosition::Origin, normalization, cache_scans: 8 }
}

/// `pairs` names the pair generation (the preset's or the `--pairs-config` file's), which a
/// resumed run must share with the run it continues.
fn train_on<S: PairSource>(
    source: &S,
    args: &TrainArgs,
    data: Vec<String>,
    pairs: &str,
) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.batch > 0 && args.steps > 0, "--batch and --steps must be positive");
    anyhow::ensure!(
        source.len() > args.val_pairs,
        "{} examples cannot spare {} validation pairs",
        source.len(),
        args.val_pairs
    );
    let n_train = source.len() - args.val_pairs;
    // Validation pairs use a seed no training step uses, so they are fixed for the run.
    let validation = (n_train..source.len())
        .map(|i| source.pair(i, u64::MAX - i as u64))
        .collect::<Result<Vec<_>, _>>()?;
    let mut trainer = trainer(args)?;
    record_provenance(&mut trainer, args, data, pairs)?;
    let (stop, out_of_time) = stop_flags(args)?;
    let summary =
        run_with_progress(&mut trainer, &Training(source, n_train), &validation, args, &stop)?;
    finish(&mut trainer, &summary, args, out_of_time.load(Ordering::Relaxed))
}

/// The trainer the flags ask for: resumed from `--checkpoint`, fine-tuned from `--init`, or
/// from scratch from `--config`.
fn trainer(args: &TrainArgs) -> anyhow::Result<Trainer> {
    let from_scratch = args.init.is_none() && !args.resume;
    let base = if from_scratch {
        TrainConfig::from_scratch(args.steps, args.seed)
    } else {
        TrainConfig::fine_tune(args.steps, args.seed)
    };
    let mut config = TrainConfig {
        batch_pairs: args.batch,
        steps_per_epoch: args.steps_per_epoch,
        validate_every: args.validate_every,
        checkpoint_every: args.checkpoint_every,
        ..base
    };
    if let Some(lr) = args.lr {
        config.sgd.lr = lr;
    }
    Ok(match (&args.config, &args.init, args.resume) {
        (_, _, true) => {
            let path = args.checkpoint.as_deref().ok_or_else(|| {
                anyhow::anyhow!("--resume needs --checkpoint FILE (the run to continue)")
            })?;
            let mut t = Trainer::resume(path)?;
            t.set_total_steps(args.steps);
            t
        }
        (_, Some(init), false) => {
            let grids = (!args.grids_m.is_empty()).then(|| args.grids_m.clone());
            if args.fpfh_input {
                let input = FpfhInput {
                    skip: args.fpfh_skip,
                    interpolate: args.fpfh_interpolate,
                    gate_bound: args.fpfh_gate_bound,
                    ..FpfhInput::default()
                };
                Trainer::adding_fpfh_input(init, grids, input, config)?
            } else {
                Trainer::from_model_file(init, grids, config)?
            }
        }
        (Some(path), None, false) => Trainer::new(&ModelConfig::from_toml_file(path)?, config)?,
        (None, None, false) => anyhow::bail!("give --config FILE, --init MODEL or --resume"),
    })
}

/// Adds this command, the revision, the training data and the pair generation to the
/// model's provenance; refuses a resume whose pairs differ from the run's.
fn record_provenance(
    trainer: &mut Trainer,
    args: &TrainArgs,
    data: Vec<String>,
    pairs: &str,
) -> anyhow::Result<()> {
    let provenance = trainer.provenance_mut();
    // A resumed run keeps the command that started it: the history reproduces the model.
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    provenance.created_by = if provenance.created_by.is_empty() {
        command
    } else {
        format!("{}; then {command}", provenance.created_by)
    };
    provenance.git_revision = git_revision();
    // A fine-tuned model carries its parent's training data (Trainer::from_model_file) and
    // adds this run's; a resumed run already lists it.
    if !args.resume {
        for entry in data {
            if !provenance.training_data.contains(&entry) {
                provenance.training_data.push(entry);
            }
        }
    }
    provenance.notes.insert("threads".into(), rayon::current_num_threads().to_string());
    // Resuming with other pairs would silently make a different run than the one recorded.
    let started_with = provenance.notes.insert("pairs".into(), pairs.to_owned());
    if let Some(before) = started_with.filter(|before| args.resume && before != pairs) {
        anyhow::bail!(
            "the checkpoint's run made its pairs with `{before}`, this command with `{pairs}`: \
             --resume needs the --preset / --pairs-config the run started with"
        );
    }
    Ok(())
}

/// The flag the trainer checks between steps, set by Ctrl-C or when `--minutes` runs out,
/// and the flag that says it was the budget.
fn stop_flags(args: &TrainArgs) -> anyhow::Result<(Arc<AtomicBool>, Arc<AtomicBool>)> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    let out_of_time = Arc::new(AtomicBool::new(false));
    if let Some(minutes) = args.minutes {
        anyhow::ensure!(
            minutes.is_finite() && minutes > 0.0,
            "--minutes must be a positive number, got {minutes}"
        );
        let (stop, out_of_time) = (Arc::clone(&stop), Arc::clone(&out_of_time));
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs_f64(minutes * 60.0));
            out_of_time.store(true, Ordering::Relaxed);
            stop.store(true, Ordering::Relaxed);
        });
    }
    Ok((stop, out_of_time))
}

/// Runs the trainer with a progress bar (a log line every 25 steps without a terminal) and
/// the validation lines.
fn run_with_progress<S: PairSource>(
    trainer: &mut Trainer,
    training: &Training<'_, S>,
    validation: &[TrainingPair],
    args: &TrainArgs,
    stop: &AtomicBool,
) -> anyhow::Result<msreg_model::trainer::TrainSummary> {
    let bar = indicatif::ProgressBar::new(args.steps);
    bar.set_position(trainer.step());
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{bar:30} {pos}/{len} steps  {msg}  elapsed {elapsed_precise}  ETA {eta_precise}",
    ) {
        bar.set_style(style);
    }
    let summary =
        trainer.run(training, validation, args.checkpoint.as_deref(), stop, &mut |event| {
            match event {
                TrainEvent::Step(s) => {
                    let message = format!(
                        "loss {:.4} (pos {:.4} neg {:.4})  lr {:.2e}  {:.2} pairs/s",
                        s.loss, s.loss_positive, s.loss_negative, s.lr, s.pairs_per_s
                    );
                    bar.set_position(s.step);
                    if bar.is_hidden() && (s.step % 25 == 0 || s.step == args.steps) {
                        eprintln!("step {}/{}: {message}", s.step, args.steps);
                    }
                    bar.set_message(message);
                }
                TrainEvent::Validation { step, report } => {
                    let line = format!(
                        "step {step}: validation FMR {:.3}, mean inlier ratio {:.3} ({} pairs)",
                        report.feature_match_recall,
                        report.mean_inlier_ratio,
                        report.inlier_ratios.len()
                    );
                    if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) }
                }
                TrainEvent::Checkpoint { step, path } => {
                    tracing::debug!(step, path = %path.display(), "checkpoint");
                }
            }
        })?;
    bar.finish();
    Ok(summary)
}

/// Records the run's totals, rewrites the checkpoint with them and writes the model, unless
/// Ctrl-C stopped the run (exit 1, the checkpoint kept); a spent `--minutes` budget writes
/// the model as if `--steps` had been reached.
fn finish(
    trainer: &mut Trainer,
    summary: &msreg_model::trainer::TrainSummary,
    args: &TrainArgs,
    out_of_time: bool,
) -> anyhow::Result<ExitCode> {
    let provenance = trainer.provenance_mut();
    if let Some(v) = &summary.last_validation {
        provenance.metrics.insert("val_feature_match_recall".into(), v.feature_match_recall);
        provenance.metrics.insert("val_mean_inlier_ratio".into(), v.mean_inlier_ratio);
    }
    if let Some(loss) = summary.last_loss {
        provenance.metrics.insert("final_loss".into(), loss);
    }
    let wall = provenance.notes.get("wall_s").and_then(|w| w.parse::<f64>().ok()).unwrap_or(0.0);
    provenance.notes.insert("wall_s".into(), format!("{:.1}", wall + summary.wall_s));
    // The trainer wrote its last checkpoint before these totals existed: rewrite it, so that a
    // resumed run adds its time and command to this one's.
    if let Some(path) = &args.checkpoint {
        trainer.save_checkpoint(path)?;
    }
    let budget_spent = summary.interrupted && out_of_time;
    if budget_spent {
        eprintln!(
            "time budget of {} minutes spent at step {}",
            args.minutes.unwrap_or(0.0),
            summary.steps
        );
    }
    if summary.interrupted && !budget_spent {
        eprintln!(
            "stopped at step {}; the checkpoint is kept: re-run with --resume to continue",
            summary.steps
        );
        return Ok(ExitCode::from(1));
    }
    trainer.save_model(&args.out)?;
    println!("{} ({} steps, {:.0} s)", args.out.display(), summary.steps, summary.wall_s);
    Ok(ExitCode::SUCCESS)
}

fn git_revision() -> Option<String> {
    let out = Command::new("git").args(["rev-parse", "HEAD"]).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}
