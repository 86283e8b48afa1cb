//! Self-describing model files: safetensors whose metadata holds the configuration and the
//! provenance (training data, steps, git revision, metrics), written atomically.
//!
//! Metadata keys: `msreg.format` ([`FORMAT`]), `msreg.config` (the configuration as TOML),
//! `msreg.provenance` (JSON) and, in training checkpoints only, `msreg.trainer` (JSON).
//! Tensor names are the network's parameter and buffer names ([`crate::network`]);
//! checkpoints add optimiser buffers under `optim.`.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::config::ModelConfig;
use crate::error::{Error, Result};
use crate::network::MsSvConv;

/// The value of the `msreg.format` metadata key this version writes and reads.
pub const FORMAT: &str = "msreg-model/1";
/// Prefix of optimiser-state tensors in a checkpoint.
pub const OPTIM_PREFIX: &str = "optim.";

/// Where a model's weights come from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Provenance {
    /// How the weights were made (e.g. `"random init"`, `"cargo xtask pretrain …"`).
    pub created_by: String,
    /// `git rev-parse HEAD` of the code that made them, when known.
    pub git_revision: Option<String>,
    /// The data trained on (folders, presets); empty for an untrained model.
    pub training_data: Vec<String>,
    /// Optimiser steps taken.
    pub steps: u64,
    /// Seed of the run.
    pub seed: Option<u64>,
    /// Named results (validation feature-match recall, final loss, …).
    pub metrics: BTreeMap<String, f64>,
    /// Anything else worth recording (wall time, thread count, parent model).
    pub notes: BTreeMap<String, String>,
}

/// A model file's contents.
#[derive(Debug, Clone)]
pub struct ModelFile {
    /// The configuration the weights belong to.
    pub config: ModelConfig,
    /// Where the weights come from.
    pub provenance: Provenance,
    /// Every tensor in the file, by name.
    pub tensors: HashMap<String, Tensor>,
    /// The trainer's state (checkpoints only).
    pub trainer_state: Option<String>,
}

/// Writes `tensors` with `config` and `provenance` (and `trainer_state` for a checkpoint) to
/// `path` atomically: a temporary file beside it, then a rename, so that a crash leaves
/// either the old file or the new one.
///
/// # Errors
/// [`Error::Io`] when the file cannot be written; [`Error::BadModelFile`] if serialisation
/// fails.
pub fn write_model_file(
    path: &Path,
    config: &ModelConfig,
    provenance: &Provenance,
    tensors: &BTreeMap<String, Tensor>,
    trainer_state: Option<&str>,
) -> Result<()> {
    let bad = |detail: String| Error::BadModelFile { path: path.to_path_buf(), detail };
    let mut meta = HashMap::new();
    meta.insert("msreg.format".to_string(), FORMAT.to_string());
    meta.insert("msreg.config".to_string(), config.to_toml_string()?);
    let provenance = serde_json::to_string(provenance).map_err(|e| bad(e.to_string()))?;
    meta.insert("msreg.provenance".to_string(), provenance);
    if let Some(state) = trainer_state {
        meta.insert("msreg.trainer".to_string(), state.to_string());
    }
    let contiguous = tensors
        .iter()
        .map(|(k, t)| Ok((k.clone(), t.contiguous()?)))
        .collect::<Result<Vec<_>>>()?;
    let bytes = safetensors::serialize(contiguous, Some(meta)).map_err(|e| bad(e.to_string()))?;
    write_atomically(path, &bytes)
}

/// Writes `bytes` to a temporary sibling of `path`, syncs it and renames it over `path`.
///
/// # Errors
/// [`Error::Io`] naming the file that failed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write as _;
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| Error::Io { path: p, source }
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let mut file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    file.write_all(bytes).map_err(io(&tmp))?;
    file.sync_all().map_err(io(&tmp))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Reads a model file or checkpoint written by [`write_model_file`].
///
/// # Errors
/// [`Error::Io`] if it cannot be read; [`Error::BadModelFile`] if it is not safetensors, has
/// no msreg metadata, or has another format version; [`Error::Config`] for an invalid
/// embedded configuration.
pub fn read_model_file(path: &Path, device: &Device) -> Result<ModelFile> {
    let bad = |detail: String| Error::BadModelFile { path: path.to_path_buf(), detail };
    let bytes =
        std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let meta = header.metadata().clone().unwrap_or_default();
    match meta.get("msreg.format").map(String::as_str) {
        Some(FORMAT) => {}
        Some(other) => return Err(bad(format!("format {other}, this build reads {FORMAT}"))),
        None => return Err(bad("no msreg metadata: not an msreg model file".into())),
    }
    let config_text = meta.get("msreg.config").ok_or_else(|| bad("no msreg.config".into()))?;
    let config = ModelConfig::from_toml_str(config_text)?;
    let provenance = match meta.get("msreg.provenance") {
        Some(p) => serde_json::from_str(p).map_err(|e| bad(format!("msreg.provenance: {e}")))?,
        None => Provenance::default(),
    };
    let tensors = candle_core::safetensors::load_buffer(&bytes, device)
        .map_err(|e| bad(format!("tensors: {e}")))?;
    Ok(ModelFile { config, provenance, tensors, trainer_state: meta.get("msreg.trainer").cloned() })
}

/// The name and shape of every parameter and buffer of `config`'s network, sorted by name.
///
/// # Errors
/// [`Error::Config`] for an invalid configuration.
pub fn expected_shapes(config: &ModelConfig) -> Result<BTreeMap<String, Vec<usize>>> {
    let varmap = VarMap::new();
    MsSvConv::new(config, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu))?;
    let data = varmap.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    Ok(data.iter().map(|(k, v)| (k.clone(), v.dims().to_vec())).collect())
}

/// Checks that `file` holds exactly the network tensors of `config` (optimiser state aside),
/// each with the expected shape and as f32.
///
/// # Errors
/// [`Error::WeightsMismatch`] naming the first missing, unexpected or misshapen tensor.
pub fn check_tensors(path: &Path, file: &ModelFile, config: &ModelConfig) -> Result<()> {
    let mismatch = |detail: String| Error::WeightsMismatch { path: path.to_path_buf(), detail };
    let expected = expected_shapes(config)?;
    for (name, shape) in &expected {
        let Some(t) = file.tensors.get(name) else {
            return Err(mismatch(format!("tensor {name} {shape:?} is missing")));
        };
        if t.dims() != shape.as_slice() {
            return Err(mismatch(format!(
                "tensor {name} has shape {:?}, the configuration {} expects {shape:?}",
                t.dims(),
                config.name
            )));
        }
        if t.dtype() != DType::F32 {
            return Err(mismatch(format!("tensor {name} is {:?}, expected f32", t.dtype())));
        }
    }
    if let Some(extra) = file
        .tensors
        .keys()
        .find(|k| !k.starts_with(OPTIM_PREFIX) && !expected.contains_key(k.as_str()))
    {
        return Err(mismatch(format!("unexpected tensor {extra} for {}", config.name)));
    }
    Ok(())
}

/// Every variable of `varmap` (parameters and buffers) by name, for [`write_model_file`].
pub fn varmap_tensors(varmap: &VarMap) -> BTreeMap<String, Tensor> {
    let data = varmap.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    data.iter().map(|(k, v)| (k.clone(), v.as_tensor().detach())).collect()
}

/// Saves a network's variables as a model file.
///
/// # Errors
/// Those of [`write_model_file`].
pub fn save_model(
    path: &Path,
    config: &ModelConfig,
    varmap: &VarMap,
    provenance: &Provenance,
) -> Result<()> {
    write_model_file(path, config, provenance, &varmap_tensors(varmap), None)
}

/// A network for inference from a model file: plain tensors (no autograd variables, so a
/// forward pass frees each activation as soon as it is used), running BatchNorm statistics.
///
/// # Errors
/// Those of [`read_model_file`] and [`check_tensors`].
pub fn load_for_inference(path: &Path, device: &Device) -> Result<(MsSvConv, ModelFile)> {
    let file = read_model_file(path, device)?;
    check_tensors(path, &file, &file.config)?;
    let weights: HashMap<String, Tensor> = file
        .tensors
        .iter()
        .filter(|(k, _)| !k.starts_with(OPTIM_PREFIX))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let vb = VarBuilder::from_tensors(weights, DType::F32, device);
    let model = MsSvConv::new(&file.config, vb)?;
    Ok((model, file))
}

/// Copies the network tensors of `file` into the variables of `varmap` (built for the same
/// configuration), for fine-tuning or resuming.
///
/// # Errors
/// [`Error::WeightsMismatch`] if a variable has no tensor of its shape in the file.
pub fn load_into_varmap(path: &Path, file: &ModelFile, varmap: &VarMap) -> Result<()> {
    let data = varmap.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    for (name, var) in data.iter() {
        let t = file.tensors.get(name).ok_or_else(|| Error::WeightsMismatch {
            path: path.to_path_buf(),
            detail: format!("tensor {name} is missing"),
        })?;
        if t.dims() != var.dims() {
            return Err(Error::WeightsMismatch {
                path: path.to_path_buf(),
                detail: format!("tensor {name}: file {:?}, model {:?}", t.dims(), var.dims()),
            });
        }
        var.set(t)?;
    }
    Ok(())
}
