//! SGD with momentum and weight decay, PyTorch's semantics (SPEC §2.3), with a state that a
//! checkpoint can hold.

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

use crate::error::{Error, Result};

/// Hyper-parameters of [`Sgd`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SgdConfig {
    /// Learning rate.
    pub lr: f64,
    /// Momentum (0.8 in the reference).
    pub momentum: f64,
    /// L2 penalty added to the gradient (1e-4 in the reference).
    pub weight_decay: f64,
}

/// `torch.optim.SGD` without dampening or Nesterov: `g = ∇ + wd·p`, `b = g` on the first step
/// and `b = μ·b + g` after, `p ← p − lr·b`. Variables without a gradient are left alone
/// (and keep their momentum), as PyTorch does.
#[derive(Debug)]
pub struct Sgd {
    vars: Vec<(String, Var)>,
    momentum: Vec<Option<Tensor>>,
    config: SgdConfig,
}

impl Sgd {
    /// An optimiser over named variables (their order is the state's order).
    pub fn new(vars: Vec<(String, Var)>, config: SgdConfig) -> Self {
        let momentum = vec![None; vars.len()];
        Self { vars, momentum, config }
    }

    /// The hyper-parameters.
    pub fn config(&self) -> SgdConfig {
        self.config
    }

    /// Sets the learning rate (the schedule's job).
    pub fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// One update from `grads`.
    ///
    /// # Errors
    /// A candle error if a gradient's shape differs from its variable's.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        let SgdConfig { lr, momentum, weight_decay } = self.config;
        for ((_, var), buf) in self.vars.iter().zip(&mut self.momentum) {
            let Some(grad) = grads.get(var.as_tensor()) else { continue };
            let p = var.as_tensor().detach();
            let mut g = grad.detach();
            if weight_decay != 0.0 {
                g = (g + (&p * weight_decay)?)?;
            }
            if momentum != 0.0 {
                g = match buf.take() {
                    Some(b) => ((b * momentum)? + g)?,
                    None => g,
                };
                *buf = Some(g.clone());
            }
            var.set(&(p - (g * lr)?)?)?;
        }
        Ok(())
    }

    /// The momentum buffers by variable name (absent before a variable's first update).
    pub fn state(&self) -> Vec<(String, Tensor)> {
        self.vars
            .iter()
            .zip(&self.momentum)
            .filter_map(|((name, _), b)| b.as_ref().map(|b| (name.clone(), b.clone())))
            .collect()
    }

    /// Restores momentum buffers saved by [`Self::state`].
    ///
    /// # Errors
    /// [`Error::Training`] for a buffer whose name is not a variable of this optimiser or
    /// whose shape differs.
    pub fn load_state(&mut self, state: Vec<(String, Tensor)>) -> Result<()> {
        for (name, tensor) in state {
            let Some(i) = self.vars.iter().position(|(n, _)| *n == name) else {
                return Err(Error::Training(format!(
                    "optimiser state for unknown variable {name}"
                )));
            };
            if tensor.dims() != self.vars[i].1.dims() {
                return Err(Error::Training(format!(
                    "optimiser state {name}: shape {:?}, variable {:?}",
                    tensor.dims(),
                    self.vars[i].1.dims()
                )));
            }
            self.momentum[i] = Some(tensor);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor, Var};

    use super::*;

    #[test]
    fn matches_torch_sgd_by_hand() {
        // Minimise ½‖p‖² from p = [1, −2]: ∇ = p. lr 0.1, μ 0.8, wd 0.1.
        let var = Var::new(&[1f64, -2.0], &Device::Cpu).unwrap();
        let config = SgdConfig { lr: 0.1, momentum: 0.8, weight_decay: 0.1 };
        let mut sgd = Sgd::new(vec![("p".into(), var.clone())], config);
        let mut expected = [1f64, -2.0];
        let mut buf = [0f64; 2];
        for step in 0..3 {
            let loss = (var.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5).unwrap();
            sgd.step(&loss.backward().unwrap()).unwrap();
            for k in 0..2 {
                let g = expected[k] + 0.1 * expected[k];
                buf[k] = if step == 0 { g } else { 0.8 * buf[k] + g };
                expected[k] -= 0.1 * buf[k];
            }
            let got = var.as_tensor().to_vec1::<f64>().unwrap();
            for k in 0..2 {
                assert!(
                    (got[k] - expected[k]).abs() < 1e-12,
                    "step {step}: {got:?} vs {expected:?}"
                );
            }
        }
        let state = sgd.state();
        assert_eq!(state.len(), 1);
        let restored = Var::new(&[0f64, 0.0], &Device::Cpu).unwrap();
        let mut other = Sgd::new(vec![("p".into(), restored)], config);
        other.load_state(state).unwrap();
        assert!(
            other
                .load_state(vec![("q".into(), Tensor::new(&[0f64], &Device::Cpu).unwrap())])
                .is_err()
        );
    }
}
