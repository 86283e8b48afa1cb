//! Training MS-SVConv on any [`PairSource`]: batches of pairs, the hardest-contrastive loss,
//! SGD with momentum and a per-epoch exponential learning rate (SPEC §2.3), periodic
//! validation, atomic checkpoints, exact resume, and a clean stop.
//!
//! ## Reproducibility
//! Everything random is a pure function of `(seed, step)`: the epoch's pair order, each
//! pair's augmentation seed, the loss's samples. A checkpoint therefore only needs the
//! weights, the BatchNorm buffers, the momentum buffers and the step; resuming from it runs
//! the same steps with the same numbers as a run that never stopped (for the same thread
//! count: parallel reductions may round differently on another).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use msreg_geometry::Correspondence;
use msreg_geometry::ports::{PairSource, TrainingPair};
use rand::SeedableRng as _;
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{FpfhInput, ModelConfig};
use crate::error::{Error, Result};
use crate::extractor::MsSvConvExtractor;
use crate::loss::{ContrastiveConfig, hardest_contrastive};
use crate::model_file::{
    OPTIM_PREFIX, Provenance, load_into_varmap, read_model_file, varmap_tensors, write_model_file,
};
use crate::network::MsSvConv;
use crate::optim::{Sgd, SgdConfig};
use crate::params::trainable_vars;
use crate::seeded_init::seeded_var_builder;
use crate::validation::{MatchTest, ValidationReport, validate};

/// The first fusion block's weight, whose columns the FPFH input extends.
const FUSION_IN_WEIGHT: &str = "fusion.0.linear.weight";
/// The parameters of the FPFH skip, new in a network the input is added to.
const FPFH_SKIP_PREFIX: &str = "fpfh_skip.";

/// The parent's tensors made to fit a network given the FPFH input: the first fusion
/// block's weight gains the input's columns and the skip's parameters appear, all zero, so
/// the network describes as its parent did (the skip's gate shut).
///
/// # Errors
/// [`Error::WeightsMismatch`] if the parent has no first fusion block.
fn widen_for_fpfh_input(
    path: &Path,
    tensors: &mut std::collections::HashMap<String, Tensor>,
    columns: usize,
    varmap: &VarMap,
) -> Result<()> {
    let weight = tensors.get(FUSION_IN_WEIGHT).ok_or_else(|| Error::WeightsMismatch {
        path: path.to_path_buf(),
        detail: format!("tensor {FUSION_IN_WEIGHT} is missing"),
    })?;
    let widened = weight.pad_with_zeros(1, 0, columns)?;
    tensors.insert(FUSION_IN_WEIGHT.to_owned(), widened);
    let data = varmap.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    for (name, var) in data.iter().filter(|(n, _)| n.starts_with(FPFH_SKIP_PREFIX)) {
        tensors.insert(name.clone(), var.as_tensor().zeros_like()?);
    }
    Ok(())
}

/// What a training run does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Pairs per optimiser step (4 in the reference).
    pub batch_pairs: usize,
    /// Steps of one epoch; `None`: `source.len() / batch_pairs` (at least 1).
    pub steps_per_epoch: Option<usize>,
    /// Total optimiser steps of the run.
    pub total_steps: u64,
    /// Initial learning rate, momentum and weight decay.
    pub sgd: SgdConfig,
    /// Learning-rate factor per epoch (`ExponentialLR`, stepped per epoch).
    pub lr_gamma_per_epoch: f64,
    /// Loss sampling and margins.
    #[serde(skip, default)]
    pub loss: ContrastiveConfig,
    /// Seed of everything random in the run.
    pub seed: u64,
    /// Write a checkpoint every this many steps (0: only at the end and on a stop).
    pub checkpoint_every: u64,
    /// Validate every this many steps (0: only at the end).
    pub validate_every: u64,
}

impl TrainConfig {
    /// The reference from-scratch schedule (SGD lr 0.1, μ 0.8, wd 1e-4, γ 0.99 per epoch,
    /// 4 pairs per step) for `total_steps` steps.
    pub fn from_scratch(total_steps: u64, seed: u64) -> Self {
        Self {
            batch_pairs: 4,
            steps_per_epoch: None,
            total_steps,
            sgd: SgdConfig { lr: 0.1, momentum: 0.8, weight_decay: 1e-4 },
            lr_gamma_per_epoch: 0.99,
            loss: ContrastiveConfig::default(),
            seed,
            checkpoint_every: 0,
            validate_every: 0,
        }
    }

    /// The reference fine-tuning schedule (UDGE: lr 1e-3, γ 0.999).
    pub fn fine_tune(total_steps: u64, seed: u64) -> Self {
        Self {
            sgd: SgdConfig { lr: 1e-3, ..Self::from_scratch(0, 0).sgd },
            lr_gamma_per_epoch: 0.999,
            ..Self::from_scratch(total_steps, seed)
        }
    }
}

/// What one step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// The step just finished (1-based: the number of steps taken).
    pub step: u64,
    /// Its epoch (0-based).
    pub epoch: u64,
    /// Learning rate used.
    pub lr: f64,
    /// Total loss.
    pub loss: f64,
    /// Positive term.
    pub loss_positive: f64,
    /// Negative term.
    pub loss_negative: f64,
    /// Pairs per second of this step (data included).
    pub pairs_per_s: f64,
}

/// Something the trainer reports as it goes (a progress bar listens).
#[derive(Debug, Clone)]
pub enum TrainEvent {
    /// A step finished.
    Step(StepReport),
    /// A validation finished after `step` steps.
    Validation {
        /// Steps taken.
        step: u64,
        /// The result.
        report: ValidationReport,
    },
    /// A checkpoint was written.
    Checkpoint {
        /// Steps taken.
        step: u64,
        /// Where.
        path: PathBuf,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// Steps taken in total (including those before a resume).
    pub steps: u64,
    /// Whether the run stopped early on request.
    pub interrupted: bool,
    /// The last validation, if any.
    pub last_validation: Option<ValidationReport>,
    /// Loss of the last step.
    pub last_loss: Option<f64>,
    /// Wall time of this invocation, seconds.
    pub wall_s: f64,
}

/// The trainer's state saved in a checkpoint's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TrainerState {
    step: u64,
    config: TrainConfig,
}

/// A network being trained, with its variables and optimiser.
pub struct Trainer {
    model_config: ModelConfig,
    config: TrainConfig,
    varmap: VarMap,
    model: MsSvConv,
    sgd: Sgd,
    step: u64,
    provenance: Provenance,
}

impl Trainer {
    /// A freshly initialised network (initialisation seeded by `config.seed`).
    ///
    /// # Errors
    /// [`Error::Config`] for invalid configurations.
    pub fn new(model_config: &ModelConfig, config: TrainConfig) -> Result<Self> {
        check_train_config(&config)?;
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, config.seed, DType::F32, &device);
        let model = MsSvConv::new(model_config, vb)?;
        let sgd = Sgd::new(trainable_vars(&varmap), config.sgd);
        let provenance = Provenance { seed: Some(config.seed), ..Provenance::default() };
        Ok(Self {
            model_config: model_config.clone(),
            config,
            varmap,
            model,
            sgd,
            step: 0,
            provenance,
        })
    }

    /// Starts from the weights of a model file (fine-tuning, e.g. UDGE), with a fresh
    /// optimiser and step 0; `grid_sizes_m` replaces the file's grids when given.
    ///
    /// # Errors
    /// Those of [`read_model_file`] and [`load_into_varmap`].
    pub fn from_model_file(
        path: &Path,
        grid_sizes_m: Option<Vec<f64>>,
        config: TrainConfig,
    ) -> Result<Self> {
        Self::fine_tuning(path, grid_sizes_m, None, config)
    }

    /// Starts from a model file as [`Self::from_model_file`] does, giving a network that has
    /// no FPFH input the input `fpfh_input` ([`ModelConfig::fpfh_input`]): the first fusion
    /// block's new columns start at zero, so the network describes exactly as the file's
    /// does until training moves them.
    ///
    /// # Errors
    /// [`Error::Config`] if the file's network already reads FPFH, or if `fpfh_input` is
    /// [`FpfhInput::histogram_only`] (which keeps nothing of the file); those of
    /// [`Self::from_model_file`].
    pub fn adding_fpfh_input(
        path: &Path,
        grid_sizes_m: Option<Vec<f64>>,
        fpfh_input: FpfhInput,
        config: TrainConfig,
    ) -> Result<Self> {
        Self::fine_tuning(path, grid_sizes_m, Some(fpfh_input), config)
    }

    fn fine_tuning(
        path: &Path,
        grid_sizes_m: Option<Vec<f64>>,
        add_fpfh_input: Option<FpfhInput>,
        config: TrainConfig,
    ) -> Result<Self> {
        let mut file = read_model_file(path, &Device::Cpu)?;
        let mut model_config = match grid_sizes_m {
            Some(g) => file.config.with_grids(g)?,
            None => file.config.clone(),
        };
        if let Some(input) = add_fpfh_input {
            if file.config.fpfh_input.is_some() {
                return Err(Error::Config(format!("{} already reads FPFH inputs", path.display())));
            }
            if input.histogram_only {
                return Err(Error::Config(format!(
                    "a histogram-only network keeps none of {}'s U-Net: train it from a \
                     configuration instead",
                    path.display()
                )));
            }
            model_config.fpfh_input = Some(input);
        }
        let mut trainer = Self::new(&model_config, config)?;
        if add_fpfh_input.is_some() {
            let columns = model_config.fpfh_columns();
            widen_for_fpfh_input(path, &mut file.tensors, columns, &trainer.varmap)?;
        }
        load_into_varmap(path, &file, &trainer.varmap)?;
        trainer.provenance.notes.insert("parent_model".into(), path.display().to_string());
        // What the parent trained on is part of what this model has seen (held-out checks).
        trainer.provenance.training_data = file.provenance.training_data;
        Ok(trainer)
    }

    /// Continues the run saved in checkpoint `path`: weights, BatchNorm buffers, momentum,
    /// step and training configuration as they were.
    ///
    /// # Errors
    /// [`Error::BadModelFile`] if the file is a model file without trainer state; those of
    /// [`load_into_varmap`] and [`Sgd::load_state`].
    pub fn resume(path: &Path) -> Result<Self> {
        let file = read_model_file(path, &Device::Cpu)?;
        let bad = |detail: String| Error::BadModelFile { path: path.to_path_buf(), detail };
        let state_text =
            file.trainer_state.as_deref().ok_or_else(|| bad("not a training checkpoint".into()))?;
        let state: TrainerState =
            serde_json::from_str(state_text).map_err(|e| bad(format!("trainer state: {e}")))?;
        let mut trainer = Self::new(&file.config, state.config)?;
        load_into_varmap(path, &file, &trainer.varmap)?;
        let momentum = file
            .tensors
            .iter()
            .filter_map(|(k, t)| k.strip_prefix(OPTIM_PREFIX).map(|n| (n.to_string(), t.clone())))
            .collect();
        trainer.sgd.load_state(momentum)?;
        trainer.step = state.step;
        trainer.provenance = file.provenance;
        Ok(trainer)
    }

    /// Changes the run's length (e.g. to extend a resumed run).
    pub fn set_total_steps(&mut self, total_steps: u64) {
        self.config.total_steps = total_steps;
    }

    /// Steps taken so far.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The network (training-mode variables).
    pub fn model(&self) -> &MsSvConv {
        &self.model
    }

    /// The variables (parameters and buffers).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The record that goes into saved files.
    pub fn provenance(&self) -> &Provenance {
        &self.provenance
    }

    /// The record that goes into saved files; callers add data and notes.
    pub fn provenance_mut(&mut self) -> &mut Provenance {
        &mut self.provenance
    }

    /// The training configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// An evaluation-mode extractor sharing the current weights.
    pub fn extractor(&self) -> MsSvConvExtractor {
        MsSvConvExtractor::new(self.model.clone())
    }

    /// The learning rate at `epoch`.
    pub fn lr_at(&self, epoch: u64) -> f64 {
        self.config.sgd.lr * self.config.lr_gamma_per_epoch.powf(epoch as f64)
    }

    fn steps_per_epoch(&self, source_len: usize) -> u64 {
        let spe = self.config.steps_per_epoch.unwrap_or(source_len / self.config.batch_pairs);
        spe.max(1) as u64
    }

    /// The pair indices and seeds of step `step` (0-based): the epoch's seeded permutation,
    /// cycled if the epoch asks for more pairs than the source has.
    fn batch_plan(&self, step: u64, source_len: usize) -> (u64, Vec<(usize, u64)>) {
        let spe = self.steps_per_epoch(source_len);
        let epoch = step / spe;
        let within = step % spe;
        let mut order: Vec<usize> = (0..source_len).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(mix(self.config.seed, 1, epoch)));
        let b = self.config.batch_pairs as u64;
        let plan = (0..b)
            .map(|k| {
                let slot = within * b + k;
                let index = order[(slot % source_len as u64) as usize];
                (index, mix(self.config.seed, 2, step * b + k))
            })
            .collect();
        (epoch, plan)
    }

    /// Runs one optimiser step on `pairs`.
    ///
    /// # Errors
    /// [`Error::Training`] for pairs without positives; network errors.
    pub fn train_step(&mut self, pairs: &[TrainingPair], epoch: u64) -> Result<StepReport> {
        let started = Instant::now();
        let lr = self.lr_at(epoch);
        self.sgd.set_lr(lr);
        let srcs: Vec<&[_]> = pairs.iter().map(|p| p.src.positions()).collect();
        let tgts: Vec<&[_]> = pairs.iter().map(|p| p.tgt.positions()).collect();
        let f0 = self.model.forward_t(&srcs, true)?;
        let f1 = self.model.forward_t(&tgts, true)?;
        let mut positives = Vec::new();
        let (mut off0, mut off1) = (0u32, 0u32);
        for p in pairs {
            positives.extend(
                p.positives.iter().map(|c| Correspondence { src: c.src + off0, tgt: c.tgt + off1 }),
            );
            off0 += p.src.len() as u32;
            off1 += p.tgt.len() as u32;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.config.seed, 3, self.step));
        let loss = hardest_contrastive(&f0, &f1, &positives, &self.config.loss, &mut rng)?;
        let value = loss.total.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        if !value.is_finite() {
            return Err(Error::Training(format!("loss is {value} at step {}", self.step)));
        }
        let grads = loss.total.backward()?;
        self.sgd.step(&grads)?;
        self.step += 1;
        Ok(StepReport {
            step: self.step,
            epoch,
            lr,
            loss: value,
            loss_positive: loss.positive,
            loss_negative: loss.negative,
            pairs_per_s: pairs.len() as f64 / started.elapsed().as_secs_f64().max(1e-9),
        })
    }

    /// Trains until `total_steps` or until `stop` is set, validating on `validation` (if
    /// any) and checkpointing to `checkpoint` (if given) as configured, at the end and on a
    /// stop. `on_event` sees every step, validation and checkpoint.
    ///
    /// # Errors
    /// [`Error::Training`] for an empty source or a step that fails; checkpoint IO errors.
    pub fn run<S: PairSource>(
        &mut self,
        source: &S,
        validation: &[TrainingPair],
        checkpoint: Option<&Path>,
        stop: &AtomicBool,
        on_event: &mut dyn FnMut(&TrainEvent),
    ) -> Result<TrainSummary> {
        if source.is_empty() {
            return Err(Error::Training("the pair source has no example".into()));
        }
        let started = Instant::now();
        let (mut last_validation, mut last_loss) = (None, None);
        let mut interrupted = false;
        let every = |n: u64, step: u64| n > 0 && step.is_multiple_of(n);
        while self.step < self.config.total_steps {
            if stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            let (epoch, plan) = self.batch_plan(self.step, source.len());
            let pairs = plan
                .par_iter()
                .map(|&(index, seed)| draw_pair(source, index, seed))
                .collect::<Result<Vec<_>>>()?;
            let report = self.train_step(&pairs, epoch)?;
            last_loss = Some(report.loss);
            on_event(&TrainEvent::Step(report));
            let done = self.step == self.config.total_steps;
            if !validation.is_empty() && (every(self.config.validate_every, self.step) || done) {
                let report = self.validate(validation)?;
                on_event(&TrainEvent::Validation { step: self.step, report: report.clone() });
                last_validation = Some(report);
            }
            if let Some(path) = checkpoint
                && (every(self.config.checkpoint_every, self.step) || done)
            {
                self.save_checkpoint(path)?;
                on_event(&TrainEvent::Checkpoint { step: self.step, path: path.to_path_buf() });
            }
        }
        if interrupted && let Some(path) = checkpoint {
            self.save_checkpoint(path)?;
            on_event(&TrainEvent::Checkpoint { step: self.step, path: path.to_path_buf() });
        }
        Ok(TrainSummary {
            steps: self.step,
            interrupted,
            last_validation,
            last_loss,
            wall_s: started.elapsed().as_secs_f64(),
        })
    }

    /// Feature-match quality on `pairs` with the current weights, in evaluation mode.
    ///
    /// # Errors
    /// Those of [`validate`].
    pub fn validate(&self, pairs: &[TrainingPair]) -> Result<ValidationReport> {
        validate(
            &self.extractor(),
            pairs,
            &MatchTest { seed: self.config.seed, ..MatchTest::default() },
        )
    }

    /// Writes a checkpoint (weights, buffers, momentum, step, configuration) atomically.
    ///
    /// # Errors
    /// Those of [`write_model_file`].
    pub fn save_checkpoint(&self, path: &Path) -> Result<()> {
        let mut tensors = varmap_tensors(&self.varmap);
        for (name, t) in self.sgd.state() {
            tensors.insert(format!("{OPTIM_PREFIX}{name}"), t);
        }
        let state = TrainerState { step: self.step, config: self.config.clone() };
        let state = serde_json::to_string(&state)
            .map_err(|e| Error::Training(format!("trainer state: {e}")))?;
        let provenance = self.provenance_now();
        write_model_file(path, &self.model_config, &provenance, &tensors, Some(&state))
    }

    /// Writes the weights and buffers (no optimiser state) as a model file.
    ///
    /// # Errors
    /// Those of [`write_model_file`].
    pub fn save_model(&self, path: &Path) -> Result<()> {
        let provenance = self.provenance_now();
        write_model_file(path, &self.model_config, &provenance, &varmap_tensors(&self.varmap), None)
    }

    fn provenance_now(&self) -> Provenance {
        Provenance { steps: self.step, seed: Some(self.config.seed), ..self.provenance.clone() }
    }
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("model", &self.model_config.name)
            .field("step", &self.step)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

fn check_train_config(config: &TrainConfig) -> Result<()> {
    let bad = |m: String| Err(Error::Config(m));
    if config.batch_pairs == 0 {
        return bad("batch_pairs is 0".into());
    }
    if config.steps_per_epoch == Some(0) {
        return bad("steps_per_epoch is 0".into());
    }
    let s = config.sgd;
    if !(s.lr.is_finite() && s.lr > 0.0) {
        return bad(format!("learning rate {} is not positive", s.lr));
    }
    if !(0.0..1.0).contains(&s.momentum) || !(0.0..f64::INFINITY).contains(&s.weight_decay) {
        return bad(format!(
            "momentum {} / weight decay {} out of range",
            s.momentum, s.weight_decay
        ));
    }
    if !(config.lr_gamma_per_epoch > 0.0 && config.lr_gamma_per_epoch <= 1.0) {
        return bad(format!("lr_gamma_per_epoch {} is not in (0, 1]", config.lr_gamma_per_epoch));
    }
    Ok(())
}

/// Draws of one pair before the source's error ends the run: the pair's own seed, then
/// seeds derived from it.
const PAIR_DRAWS: u64 = 4;
/// The `mix` stream of those derived seeds.
const PAIR_DRAW_STREAM: u64 = 4;

/// Pair `index` of `source` for `seed`, drawn again with seeds derived from `seed` (so a
/// resumed run draws the same) when the source fails: a UDGE pair of a sparse scan can miss
/// its floor of positive points for an unlucky seed (crops that overlap too little), and one
/// such draw should not end hours of training. A source that fails for every draw (an
/// unreadable scan) still ends it, with the last error.
///
/// # Errors
/// [`Error::Training`] naming the pair, its seed and the source's last error.
fn draw_pair<S: PairSource>(source: &S, index: usize, seed: u64) -> Result<TrainingPair> {
    let mut last_error = String::new();
    for draw in 0..PAIR_DRAWS {
        let draw_seed = if draw == 0 { seed } else { mix(seed, PAIR_DRAW_STREAM, draw) };
        match source.pair(index, draw_seed) {
            Ok(pair) => return Ok(pair),
            Err(e) => {
                tracing::warn!(index, seed = draw_seed, error = %e, "pair not drawn");
                last_error = e.to_string();
            }
        }
    }
    Err(Error::Training(format!("pair {index} (seed {seed}, {PAIR_DRAWS} draws): {last_error}")))
}

/// A seed for stream `stream` at position `k` of the run seeded `seed` (SplitMix64 finaliser:
/// nearby inputs give unrelated outputs).
fn mix(seed: u64, stream: u64, k: u64) -> u64 {
    let mut z = seed
        .wrapping_add(stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(k.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
