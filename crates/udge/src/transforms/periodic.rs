//! `PeriodicSampling` (../shared/SPEC.md §3.3): concentric spherical shells, the
//! density pattern of UDGE's ETH and TUM pipelines.

use nalgebra::{Point3, Vector3};
use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::{Transform, non_empty};
use crate::error::Result;
use crate::param::{Scalar, ValidRange};
use crate::tracked::TrackedCloud;

/// Keeps point `p` iff `cos(2π‖p − c‖ / T) > cos(πρ)`: shells of thickness `ρT` every `T`
/// metres around `c = b · U[0,1)³ ⊙ (max − min) + min` (the cloud's bounding box). With
/// `b = 1` the centre lies in the box; with a large `b` it lies far away and the shells are
/// nearly planar bands. `ρ = 1` keeps everything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicSampling {
    period_m: Scalar,
    prop: Scalar,
    box_multiplier: Scalar,
}

impl PeriodicSampling {
    /// Period `T` (metres), kept proportion `ρ` in (0, 1] and box multiplier `b`, each
    /// re-drawn on every call.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a non-positive period or multiplier, or `ρ`
    /// outside (0, 1].
    pub fn new(period_m: Scalar, prop: Scalar, box_multiplier: Scalar) -> Result<Self> {
        period_m.validate("periodic_sampling.period_m", ValidRange::POSITIVE)?;
        prop.validate("periodic_sampling.prop", ValidRange::FRACTION)?;
        box_multiplier.validate("periodic_sampling.box_multiplier", ValidRange::POSITIVE)?;
        Ok(Self { period_m, prop, box_multiplier })
    }
}

impl Transform for PeriodicSampling {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        non_empty(&cloud, "PeriodicSampling")?;
        let period = self.period_m.sample(rng);
        let prop = self.prop.sample(rng);
        let b = self.box_multiplier.sample(rng);
        let (lo, hi) = cloud
            .cloud()
            .bounding_box()
            .ok_or(crate::Error::EmptyCloud { op: "PeriodicSampling" })?;
        let (lo, hi) = (lo.cast::<f64>(), hi.cast::<f64>());
        let u = Vector3::new(rng.random::<f64>(), rng.random::<f64>(), rng.random::<f64>());
        let c: Point3<f64> = lo + (u.component_mul(&(hi - lo))) * b;
        let omega = 2.0 * std::f64::consts::PI / period;
        let threshold = (std::f64::consts::PI * prop).cos();
        cloud.retain("PeriodicSampling", |p| {
            (omega * (p.cast::<f64>() - c).norm()).cos() > threshold
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn keeps_about_rho_of_a_uniform_cloud() {
        let base = uniform_cube(100_000, 0.0, 4.0, 7);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (rho, b) in [(0.15, 1.0), (0.3, 1.0), (0.25, 10.0), (0.5, 3.0)] {
            let t = PeriodicSampling::new(Scalar::Fixed(0.1), Scalar::Fixed(rho), Scalar::Fixed(b))
                .unwrap();
            for _ in 0..3 {
                let kept = t.apply(base.clone(), &mut rng).unwrap().len() as f64 / 100_000.0;
                assert!((kept - rho).abs() < 0.02, "ρ = {rho}, b = {b}: kept {kept}");
            }
        }
        let all = PeriodicSampling::new(Scalar::Fixed(0.1), Scalar::Fixed(1.0), Scalar::Fixed(1.0))
            .unwrap()
            .apply(base.clone(), &mut rng)
            .unwrap();
        assert!(all.len() as f64 > 0.999 * 100_000.0);
    }

    #[test]
    fn keeps_exactly_the_points_on_the_shells_around_the_box_centre() {
        // Replay the centre draw from a clone of the RNG (fixed parameters draw nothing),
        // then check the kept set point by point against the formula.
        let base = uniform_cube(20_000, -1.0, 1.0, 1);
        let t = PeriodicSampling::new(Scalar::Fixed(0.2), Scalar::Fixed(0.2), Scalar::Fixed(1.0))
            .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut replay = rng.clone();
        let kept = t.apply(base.clone(), &mut rng).unwrap();
        let (lo, hi) = base.cloud().bounding_box().unwrap();
        let (lo, hi) = (lo.cast::<f64>(), hi.cast::<f64>());
        let u =
            Vector3::new(replay.random::<f64>(), replay.random::<f64>(), replay.random::<f64>());
        let c = lo + u.component_mul(&(hi - lo));
        let omega = 2.0 * std::f64::consts::PI / 0.2;
        let threshold = (std::f64::consts::PI * 0.2).cos();
        let expected: Vec<u32> = base
            .cloud()
            .positions()
            .iter()
            .enumerate()
            .filter(|(_, p)| (omega * (p.cast::<f64>() - c).norm()).cos() > threshold)
            .map(|(i, _)| i as u32)
            .collect();
        assert_eq!(kept.ids(), &expected[..]);
        assert!(
            PeriodicSampling::new(Scalar::Fixed(0.0), Scalar::Fixed(0.2), Scalar::Fixed(1.0))
                .is_err()
        );
        assert!(
            PeriodicSampling::new(Scalar::Fixed(0.1), Scalar::Fixed(1.2), Scalar::Fixed(1.0))
                .is_err()
        );
    }
}
