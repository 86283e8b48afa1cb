//! Shrinking a trained model's learned correction toward its invariant input (issue #20).
//!
//! A model with the FPFH skip describes a point by `normalize(S(h) + h·Δᵀ + w(g)·learned)`:
//! its multi-scale FPFH input `h` and a learned correction that starts at zero (Δ = 0,
//! g = 0). Scaling the correction by `α` — Δ by `α`, the gate so that `w(g)` scales by `α`,
//! the rest of the weights untouched — describes by `normalize(S(h) + α·(h·Δᵀ + w(g)·
//! learned))`: before normalisation, the linear interpolation between the untrained input
//! (`α = 0`) and the model as trained (`α = 1`). This is WiSE-FT's robust fine-tuning
//! (Wortsman et al., CVPR 2022: interpolating a fine-tuned model toward its starting point
//! keeps most of the fine-tuning's gain on its own domain and less of its loss on others),
//! exact here because the correction enters linearly; docs/MODELS.md chooses `α` on the
//! validation protocols.

use candle_core::Tensor;

use crate::error::{Error, Result};
use crate::model_file::{ModelFile, OPTIM_PREFIX};

/// The model of `file` with its FPFH skip's learned correction scaled by `alpha`: Δ times
/// `alpha`, and the gate `g` replaced by the gate whose weight is `alpha · w(g)` (`alpha · g`
/// without a gate bound; `b · atanh(alpha · tanh(g / b))` under a bound `b`). Every other
/// tensor is kept; optimiser state and trainer state are dropped (the result is a model, not
/// a checkpoint to resume), and the provenance records the scale.
///
/// # Errors
/// [`Error::Config`] for a model without the FPFH skip or an `alpha` outside [0, 1]; a
/// candle error for a malformed tensor.
pub fn scale_correction(file: &ModelFile, alpha: f64) -> Result<ModelFile> {
    if !(0.0..=1.0).contains(&alpha) {
        return Err(Error::Config(format!("correction scale {alpha} is not in [0, 1]")));
    }
    let Some(input) = file.config.fpfh_input.as_ref().filter(|i| i.skip) else {
        return Err(Error::Config(
            "only a model with the FPFH skip has a correction to scale".into(),
        ));
    };
    let tensor = |name: &str| {
        file.tensors
            .get(name)
            .ok_or_else(|| Error::Config(format!("the model file has no tensor {name}")))
    };
    let delta = (tensor("fpfh_skip.delta")? * alpha)?;
    let gate = tensor("fpfh_skip.gate")?.to_vec1::<f32>()?;
    let scaled_gate: Vec<f32> = gate
        .iter()
        .map(|&g| {
            let g = f64::from(g);
            let scaled = match input.gate_bound {
                Some(b) => b * (alpha * (g / b).tanh()).atanh(),
                None => alpha * g,
            };
            scaled as f32
        })
        .collect();
    let device = delta.device().clone();
    let mut tensors: std::collections::HashMap<String, Tensor> = file
        .tensors
        .iter()
        .filter(|(name, _)| !name.starts_with(OPTIM_PREFIX))
        .map(|(name, t)| (name.clone(), t.clone()))
        .collect();
    tensors.insert("fpfh_skip.delta".into(), delta);
    tensors.insert("fpfh_skip.gate".into(), Tensor::from_vec(scaled_gate, gate.len(), &device)?);
    let mut provenance = file.provenance.clone();
    let previous = provenance.notes.get("correction_scale").and_then(|s| s.parse::<f64>().ok());
    // Scales compose: a scaled model scaled again is the original scaled by the product.
    let total = previous.unwrap_or(1.0) * alpha;
    provenance.notes.insert("correction_scale".into(), total.to_string());
    Ok(ModelFile { config: file.config.clone(), provenance, tensors, trainer_state: None })
}
