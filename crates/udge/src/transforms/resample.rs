//! `FixedPoints` (PyG, `replace=True`; ../shared/SPEC.md §3.3): a fixed number of points
//! drawn with replacement.

use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::{Transform, non_empty};
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// Draws `n` rows uniformly **with replacement**, so the output has exactly `n` points and
/// may repeat some; a later grid sampling removes the repeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedPoints {
    n: usize,
}

impl FixedPoints {
    /// Resample to `n` points.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for `n == 0` or `n > u32::MAX`.
    pub fn new(n: usize) -> Result<Self> {
        if n == 0 || u32::try_from(n).is_err() {
            return Err(invalid("fixed_points.n", n, "must be in 1..=u32::MAX"));
        }
        Ok(Self { n })
    }
}

impl Transform for FixedPoints {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        non_empty(&cloud, "FixedPoints")?;
        let len = cloud.len() as u32;
        let rows: Vec<u32> = (0..self.n).map(|_| rng.random_range(0..len)).collect();
        cloud.select(&rows)
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;

    #[test]
    fn draws_exactly_n_with_replacement() {
        let base = uniform_cube(1000, 0.0, 1.0, 3);
        let out =
            FixedPoints::new(1000).unwrap().apply(base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(out.len(), 1000);
        let mut ids = out.ids().to_vec();
        ids.sort_unstable();
        ids.dedup();
        // With replacement, n draws out of n keep about 1 − 1/e = 63 % distinct points.
        let distinct = ids.len() as f64 / 1000.0;
        assert!((distinct - 0.632).abs() < 0.04, "distinct fraction {distinct}");
        // Upsampling works too.
        let small = uniform_cube(3, 0.0, 1.0, 4);
        let up =
            FixedPoints::new(10).unwrap().apply(small, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(up.len(), 10);
        assert!(up.ids().iter().all(|&i| i < 3));
        let empty = crate::tracked::TrackedCloud::new(Default::default()).unwrap();
        assert!(
            FixedPoints::new(5).unwrap().apply(empty, &mut ChaCha8Rng::seed_from_u64(1)).is_err()
        );
        assert!(FixedPoints::new(0).is_err());
    }
}
