//! `RandomScaleAnisotropic` (../shared/SPEC.md §3.3): an independent factor per axis.

use nalgebra::{Matrix3, Vector3};
use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::Transform;
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// Scales by `s_a ~ U(min, max)` on each axis independently, `p ← p ⊙ s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomScaleAnisotropic {
    min: f64,
    max: f64,
}

impl RandomScaleAnisotropic {
    /// Factors uniform in `[min, max)` (0.9, 1.2 in every preset).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] unless `0 < min <= max` and both are finite.
    pub fn new(min: f64, max: f64) -> Result<Self> {
        if !(min > 0.0 && min <= max && max.is_finite()) {
            return Err(invalid("scale", format!("{min}..{max}"), "needs 0 < min <= max"));
        }
        Ok(Self { min, max })
    }
}

impl Transform for RandomScaleAnisotropic {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        let mut draw =
            || if self.max > self.min { rng.random_range(self.min..self.max) } else { self.min };
        let s = Vector3::new(draw(), draw(), draw());
        cloud.apply_linear(&Matrix3::from_diagonal(&s))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn factors_are_independent_per_axis_and_in_range() {
        let t = RandomScaleAnisotropic::new(0.9, 1.2).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let base = uniform_cube(100, -1.0, 1.0, 9);
        let mut unequal = 0;
        for _ in 0..200 {
            let out = t.apply(base.clone(), &mut rng).unwrap();
            let m = out.t_cloud_from_base();
            let s = [m[(0, 0)], m[(1, 1)], m[(2, 2)]];
            assert!(s.iter().all(|v| (0.9..1.2).contains(v)), "{s:?}");
            unequal += usize::from((s[0] - s[1]).abs() > 1e-3);
            for (p, q) in out.cloud().positions().iter().zip(base.cloud().positions()) {
                for a in 0..3 {
                    assert!((f64::from(p[a]) - s[a] * f64::from(q[a])).abs() < 1e-5);
                }
            }
        }
        assert!(unequal > 180, "factors look isotropic: {unequal}/200 differ");
        assert!(RandomScaleAnisotropic::new(0.0, 1.0).is_err());
        assert!(RandomScaleAnisotropic::new(1.2, 0.9).is_err());
    }
}
