//! The hardest-contrastive loss of FCGF as TP3D configures it for MS-SVConv (SPEC §2.1).

use std::collections::HashSet;

use candle_core::Tensor;
use msreg_geometry::Correspondence;
use rand::Rng;
use rand::seq::index::sample;

use crate::error::{Error, Result};

/// Sampling sizes and margins (`ms_svconv_base.yaml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContrastiveConfig {
    /// Positive pairs used per batch (more are subsampled uniformly).
    pub num_pos: usize,
    /// Random candidates per side among which the hardest negative is searched.
    pub num_hn_samples: usize,
    /// Margin on the squared positive distance.
    pub pos_margin: f64,
    /// Margin on the negative distance.
    pub neg_margin: f64,
}

impl Default for ContrastiveConfig {
    /// The reference values: 1024 positives, 256 candidates, margins 0.1 and 1.4.
    fn default() -> Self {
        Self { num_pos: 1024, num_hn_samples: 256, pos_margin: 0.1, neg_margin: 1.4 }
    }
}

/// The loss and its two terms.
#[derive(Debug, Clone)]
pub struct ContrastiveLoss {
    /// `L_pos + L_neg`, a scalar tensor to differentiate.
    pub total: Tensor,
    /// `mean relu(‖f0 − f1‖² − pos_margin)` over the sampled positives.
    pub positive: f64,
    /// `½ (mean relu(neg_margin − d01)² + mean relu(neg_margin − d10)²)`.
    pub negative: f64,
}

/// Hardest-contrastive loss on the batch's concatenated descriptors `f0` (`N0 × D`, the
/// sources) and `f1` (`N1 × D`, the targets) with positive pairs `positives` (row indices
/// into `f0`, `f1`).
///
/// For each sampled positive (a, b) the hardest negative of `f0[a]` is its nearest row among
/// `num_hn_samples` random rows of `f1`, and symmetrically; a negative that is itself a
/// positive pair of the full list is dropped (exact pairs only, as the reference hashes
/// them). A side whose negatives are all dropped contributes 0. `rng` drives the sampling.
///
/// # Errors
/// [`Error::Training`] if there is no positive, an index is out of range, or the
/// descriptor matrices disagree in width.
pub fn hardest_contrastive<R: Rng>(
    f0: &Tensor,
    f1: &Tensor,
    positives: &[Correspondence],
    config: &ContrastiveConfig,
    rng: &mut R,
) -> Result<ContrastiveLoss> {
    let (n0, d0) = f0.dims2()?;
    let (n1, d1) = f1.dims2()?;
    if d0 != d1 {
        return Err(Error::Training(format!("descriptor widths differ: {d0} vs {d1}")));
    }
    if positives.is_empty() {
        return Err(Error::Training("a batch without positive pairs".into()));
    }
    if let Some(c) = positives.iter().find(|c| c.src as usize >= n0 || c.tgt as usize >= n1) {
        return Err(Error::Training(format!(
            "positive ({}, {}) outside {n0} source / {n1} target rows",
            c.src, c.tgt
        )));
    }
    let chosen: Vec<Correspondence> = if positives.len() > config.num_pos {
        sample(rng, positives.len(), config.num_pos).into_iter().map(|i| positives[i]).collect()
    } else {
        positives.to_vec()
    };
    let sel0: Vec<u32> =
        sample(rng, n0, config.num_hn_samples.min(n0)).into_iter().map(|i| i as u32).collect();
    let sel1: Vec<u32> =
        sample(rng, n1, config.num_hn_samples.min(n1)).into_iter().map(|i| i as u32).collect();
    let pos0: Vec<u32> = chosen.iter().map(|c| c.src).collect();
    let pos1: Vec<u32> = chosen.iter().map(|c| c.tgt).collect();

    let rows = |f: &Tensor, idx: &[u32]| -> Result<Tensor> {
        Ok(f.index_select(&Tensor::new(idx, f.device())?, 0)?)
    };
    let (pos_f0, pos_f1) = (rows(f0, &pos0)?, rows(f1, &pos1)?);

    // The argmin is a discrete choice: find it on detached values, then differentiate only
    // through the distances of the chosen pairs.
    let hardest = |anchors: &Tensor, candidates: &[u32], pool: &Tensor| -> Result<Vec<u32>> {
        let a = anchors.detach().to_dtype(candle_core::DType::F32)?.to_vec2::<f32>()?;
        let c = rows(pool, candidates)?.detach().to_dtype(candle_core::DType::F32)?;
        let c = c.to_vec2::<f32>()?;
        Ok(a.iter()
            .map(|row| {
                let best = c
                    .iter()
                    .map(|cand| row.iter().zip(cand).map(|(x, y)| (x - y) * (x - y)).sum::<f32>())
                    .enumerate()
                    .min_by(|x, y| x.1.total_cmp(&y.1))
                    .map_or(0, |(j, _)| j);
                candidates[best]
            })
            .collect())
    };
    let neg1 = hardest(&pos_f0, &sel1, f1)?;
    let neg0 = hardest(&pos_f1, &sel0, f0)?;

    let positive_set: HashSet<(u32, u32)> = positives.iter().map(|c| (c.src, c.tgt)).collect();
    let keep = |pairs: Vec<(u32, u32)>| -> (Vec<u32>, Vec<u32>) {
        pairs.into_iter().filter(|p| !positive_set.contains(p)).unzip()
    };
    let (a01, b01) = keep(pos0.iter().copied().zip(neg1).collect());
    let (a10, b10) = keep(neg0.into_iter().zip(pos1.iter().copied()).collect());

    let pos_term = (((&pos_f0 - &pos_f1)?.sqr()?.sum(1)? - config.pos_margin)?.relu()?.mean_all())?;
    let neg_side = |src: &[u32], tgt: &[u32]| -> Result<Option<Tensor>> {
        if src.is_empty() {
            return Ok(None);
        }
        let d = ((rows(f0, src)? - rows(f1, tgt)?)?.sqr()?.sum(1)? + 1e-7)?.sqrt()?;
        Ok(Some(d.affine(-1.0, config.neg_margin)?.relu()?.sqr()?.mean_all()?))
    };
    let zero = || pos_term.zeros_like();
    let n01 = neg_side(&a01, &b01)?.map_or_else(zero, Ok)?;
    let n10 = neg_side(&a10, &b10)?.map_or_else(zero, Ok)?;
    let neg_term = ((n01 + n10)? * 0.5)?;
    let total = (&pos_term + &neg_term)?;
    let scalar = |t: &Tensor| -> Result<f64> {
        Ok(t.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()?)
    };
    Ok(ContrastiveLoss { positive: scalar(&pos_term)?, negative: scalar(&neg_term)?, total })
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::SeedableRng as _;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn corr(src: u32, tgt: u32) -> Correspondence {
        Correspondence { src, tgt }
    }

    /// The default loss of two 2-d descriptors per side with positives (0, 0) and (1, 1).
    fn two_point_loss(f0: [[f32; 2]; 2], f1: [[f32; 2]; 2]) -> ContrastiveLoss {
        let f0 = Tensor::new(&f0, &Device::Cpu).unwrap();
        let f1 = Tensor::new(&f1, &Device::Cpu).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let positives = [corr(0, 0), corr(1, 1)];
        hardest_contrastive(&f0, &f1, &positives, &ContrastiveConfig::default(), &mut rng).unwrap()
    }

    #[test]
    fn hand_computed_two_point_case() {
        // f0 = {e0, e1}, f1 = {e0, -e1}; positives (0,0), (1,1). Every row is a candidate.
        let loss = two_point_loss([[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, -1.0]]);
        // Positives: 0 and ‖e1 + e1‖² = 4 → relu(0 − .1) = 0, relu(4 − .1) = 3.9; mean 1.95.
        assert!((loss.positive - 1.95).abs() < 1e-6, "{}", loss.positive);
        // f0[0]'s nearest target is f1[0] = its positive (dropped); f0[1]'s nearest is
        // f1[0] at √2 → relu(1.4 − √2)² = 0. Same for the other side.
        assert!(loss.negative.abs() < 1e-9, "{}", loss.negative);
        let total = loss.total.to_scalar::<f32>().unwrap();
        assert!((f64::from(total) - 1.95).abs() < 1e-6);
    }

    #[test]
    fn close_negatives_are_penalised() {
        // Two nearly identical sources matched to two different targets: each source's
        // hardest negative is the other's positive, at distance ≈ 0.
        let loss = two_point_loss([[1.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [1.0, 0.0]]);
        assert!(loss.positive.abs() < 1e-9);
        // All candidates tie, so both anchors of a side pick the same first candidate: one of
        // the two picks is the anchor's own positive (dropped), the other is kept at
        // d = sqrt(0 + 1e-7).
        let expected = (1.4 - 1e-7f64.sqrt()).powi(2);
        assert!((loss.negative - expected).abs() < 1e-4, "{} vs {expected}", loss.negative);
    }

    #[test]
    fn bad_input_is_an_error() {
        let f = Tensor::zeros((2, 4), candle_core::DType::F32, &Device::Cpu).unwrap();
        let g = Tensor::zeros((2, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let c = ContrastiveConfig::default();
        assert!(hardest_contrastive(&f, &f, &[], &c, &mut rng).is_err());
        assert!(hardest_contrastive(&f, &g, &[corr(0, 0)], &c, &mut rng).is_err());
        assert!(hardest_contrastive(&f, &f, &[corr(2, 0)], &c, &mut rng).is_err());
    }
}
