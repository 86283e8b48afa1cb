//! Combinators: identity, sequential composition, and the reference's `LotteryTransform`.

use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::Transform;
use crate::error::{Result, invalid};
use crate::tracked::TrackedCloud;

/// Leaves the cloud as it is (the "no periodic sampling" tickets of a lottery).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity;

impl Transform for Identity {
    fn apply(&self, cloud: TrackedCloud, _rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        Ok(cloud)
    }
}

/// Applies its steps in order.
#[derive(Debug)]
pub struct Compose {
    steps: Vec<Box<dyn Transform>>,
}

impl Compose {
    /// The steps, first applied first. An empty list is the identity.
    pub fn new(steps: Vec<Box<dyn Transform>>) -> Self {
        Self { steps }
    }
}

impl Transform for Compose {
    fn apply(&self, mut cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        for step in &self.steps {
            cloud = step.apply(cloud, rng)?;
        }
        Ok(cloud)
    }
}

/// Applies one of its options, chosen uniformly on every call.
#[derive(Debug)]
pub struct Lottery {
    options: Vec<Box<dyn Transform>>,
}

impl Lottery {
    /// A lottery over `options`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for an empty list.
    pub fn new(options: Vec<Box<dyn Transform>>) -> Result<Self> {
        if options.is_empty() {
            return Err(invalid("lottery.options", "[]", "a lottery needs at least one option"));
        }
        Ok(Self { options })
    }

    /// The option a draw picks (exposed so that tests and previews can tell which ran).
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> usize {
        rng.random_range(0..self.options.len())
    }
}

impl Transform for Lottery {
    fn apply(&self, cloud: TrackedCloud, rng: &mut ChaCha8Rng) -> Result<TrackedCloud> {
        let k = self.draw(rng);
        self.options[k].apply(cloud, rng)
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;
    use crate::transforms::test_clouds::uniform_cube;
    use crate::transforms::{FixedPoints, GridMode, GridSampling};

    #[test]
    fn lottery_picks_each_option_about_equally() {
        let lottery = Lottery::new(vec![
            Box::new(Identity),
            Box::new(FixedPoints::new(1).unwrap()),
            Box::new(FixedPoints::new(2).unwrap()),
        ])
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut counts = [0usize; 3];
        let base = uniform_cube(10, 0.0, 1.0, 1);
        for _ in 0..3000 {
            let out = lottery.apply(base.clone(), &mut rng).unwrap();
            counts[match out.len() {
                10 => 0,
                1 => 1,
                _ => 2,
            }] += 1;
        }
        assert!(counts.iter().all(|&c| (850..1150).contains(&c)), "{counts:?}");
        assert!(Lottery::new(vec![]).is_err());
    }

    #[test]
    fn compose_applies_in_order() {
        // Resample to 5 points, then a grid so coarse that one point is left: in the other
        // order, 5 points would remain.
        let steps: Vec<Box<dyn Transform>> = vec![
            Box::new(FixedPoints::new(5).unwrap()),
            Box::new(GridSampling::new(100.0, GridMode::Last).unwrap()),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let out = Compose::new(steps).apply(uniform_cube(50, 0.0, 1.0, 2), &mut rng).unwrap();
        assert_eq!(out.len(), 1);
    }
}
