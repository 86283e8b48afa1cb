//! Averages of a per-pair quantity over a benchmark made of scenes: the mean over all pairs
//! and the mean of the per-scene means. The TP3D script prints per-scene means, and whether
//! the paper averages per pair or per scene is unverified (../shared/SPEC.md §4.1 step 5), so
//! both are reported.

use crate::error::{Error, Result};

/// The two averages of a per-pair quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Averages {
    /// Mean over all pairs of all scenes (every pair weighs the same).
    pub over_pairs: f64,
    /// Mean of the per-scene means (every scene weighs the same).
    pub over_scenes: f64,
}

/// Both averages of `per_scene[s][p]`, the value of pair `p` of scene `s`.
///
/// # Errors
/// [`Error::InvalidInput`] if there is no scene, a scene has no pair, or a value is not
/// finite.
pub fn averages<S: AsRef<[f64]>>(per_scene: &[S]) -> Result<Averages> {
    if per_scene.is_empty() {
        return Err(Error::InvalidInput { what: "per_scene", reason: "no scene".into() });
    }
    let (mut sum, mut count, mut sum_of_means) = (0.0, 0usize, 0.0);
    for (s, scene) in per_scene.iter().enumerate() {
        let values = scene.as_ref();
        if values.is_empty() {
            return Err(Error::InvalidInput {
                what: "per_scene",
                reason: format!("scene {s} has no pair"),
            });
        }
        if let Some(p) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidInput {
                what: "per_scene",
                reason: format!("scene {s}, pair {p}: value {} is not finite", values[p]),
            });
        }
        let scene_sum: f64 = values.iter().sum();
        sum += scene_sum;
        count += values.len();
        sum_of_means += scene_sum / values.len() as f64;
    }
    Ok(Averages {
        over_pairs: sum / count as f64,
        over_scenes: sum_of_means / per_scene.len() as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_and_scene_means_differ_on_unbalanced_scenes() {
        // Scene A: 3 pairs, all successes (mean 1); scene B: 1 pair, a failure (mean 0).
        // Over pairs: 3 / 4 = 0.75; over scenes: (1 + 0) / 2 = 0.5.
        let a = averages(&[vec![1.0, 1.0, 1.0], vec![0.0]]).unwrap();
        assert!((a.over_pairs - 0.75).abs() < 1e-15);
        assert!((a.over_scenes - 0.5).abs() < 1e-15);
    }

    #[test]
    fn rejects_empty_and_non_finite_input() {
        assert!(averages::<Vec<f64>>(&[]).is_err());
        assert!(averages(&[vec![1.0], vec![]]).is_err());
        assert!(averages(&[vec![f64::NAN]]).is_err());
    }
}
