//! Trainable parameters versus buffers, counted the way PyTorch counts `parameters()`.

use candle_nn::VarMap;

/// Whether a variable name is a BatchNorm running statistic (a buffer: saved with the
/// weights, never optimised, not counted as a parameter).
pub fn is_buffer(name: &str) -> bool {
    name.ends_with(".running_mean") || name.ends_with(".running_var")
}

/// The trainable variables of `varmap` with their names, sorted by name (a stable order for
/// optimisers and checkpoints).
pub fn trainable_vars(varmap: &VarMap) -> Vec<(String, candle_core::Var)> {
    let data = varmap.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut vars: Vec<(String, candle_core::Var)> = data
        .iter()
        .filter(|(name, _)| !is_buffer(name))
        .map(|(name, var)| (name.clone(), var.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars
}

/// Number of scalars in the trainable variables of `varmap`.
pub fn count_parameters(varmap: &VarMap) -> usize {
    trainable_vars(varmap).iter().map(|(_, v)| v.elem_count()).sum()
}
