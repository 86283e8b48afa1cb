//! `RandomNoise` (../shared/SPEC.md §3.3): clipped Gaussian jitter per coordinate.

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;

use super::{Transform, standard_normal};
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// `p += clamp(σ·N(0, 1), −clip, clip)` per coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomNoise {
    sigma_m: f64,
    clip_m: f64,
}

impl RandomNoise {
    /// Noise of standard deviation `sigma_m`, each offset clipped to `±clip_m`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a negative or non-finite value.
    pub fn new(sigma_m: f64, clip_m: f64) -> Result<Self> {
        for (name, v) in [("noise.sigma_m", sigma_m), ("noise.clip_m", clip_m)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(name, v, "must be non-negative and finite"));
            }
        }
        Ok(Self { sigma_m, clip_m })
    }

    /// The largest offset a coordinate can get, metres.
    pub fn clip_m(&self) -> f64 {
        self.clip_m
    }
}

impl Transform for RandomNoise {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        let mut draw =
            || (self.sigma_m * standard_normal(rng)).clamp(-self.clip_m, self.clip_m) as f32;
        let offsets: Vec<Vector3<f32>> =
            (0..cloud.len()).map(|_| Vector3::new(draw(), draw(), draw())).collect();
        cloud.displace(&offsets)
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn offsets_are_clipped_and_have_the_requested_spread() {
        let t = RandomNoise::new(0.01, 0.015).unwrap();
        let base = uniform_cube(20_000, 0.0, 1.0, 1);
        let out = t.apply(base.clone(), &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        let d: Vec<f64> = out
            .cloud()
            .positions()
            .iter()
            .zip(base.cloud().positions())
            .flat_map(|(p, q)| (p - q).iter().map(|v| f64::from(*v)).collect::<Vec<_>>())
            .collect();
        assert!(d.iter().all(|v| v.abs() <= 0.015 + 1e-6));
        // Clipping at 1.5σ: some offsets sit on the clip, the spread is below σ but close.
        let clipped = d.iter().filter(|v| v.abs() > 0.015 - 1e-6).count() as f64 / d.len() as f64;
        assert!((clipped - 0.1336).abs() < 0.01, "clipped fraction {clipped}");
        let std = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        assert!(std > 0.008 && std < 0.0095, "std {std}");
        assert_eq!(out.ids(), base.ids());
        assert!(RandomNoise::new(-0.1, 0.1).is_err());
    }
}
