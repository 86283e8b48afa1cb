//! Random parameters: a value a transform re-draws on every call (the reference's
//! `RandomParamTransform`, ../shared/SPEC.md §3.3).

use rand::Rng as _;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use crate::error::{Result, invalid};

/// A scalar parameter: fixed, or drawn anew on every application.
///
/// In TOML: a number (`5.0`), a float range (`{ min = 0.4, max = 1.5 }`, uniform in
/// `[min, max)`), or an integer range (`{ int_min = 1, int_max = 6 }`, an integer uniform
/// in `[int_min, int_max)`, the reference's `int(U[min, max))`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Scalar {
    /// Always this value.
    Fixed(f64),
    /// Uniform in `[min, max)`; `min == max` is allowed and gives `min`.
    Uniform {
        /// Lower bound (inclusive).
        min: f64,
        /// Upper bound (exclusive).
        max: f64,
    },
    /// An integer uniform in `[int_min, int_max)`.
    UniformInt {
        /// Lower bound (inclusive).
        int_min: i64,
        /// Upper bound (exclusive), greater than `int_min`.
        int_max: i64,
    },
}

impl Scalar {
    /// A uniform range `[min, max)`.
    pub fn uniform(min: f64, max: f64) -> Self {
        Self::Uniform { min, max }
    }

    /// One draw.
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        match *self {
            Self::Fixed(v) => v,
            Self::Uniform { min, max } if max > min => rng.random_range(min..max),
            Self::Uniform { min, .. } => min,
            Self::UniformInt { int_min, int_max } if int_max > int_min => {
                rng.random_range(int_min..int_max) as f64
            }
            Self::UniformInt { int_min, .. } => int_min as f64,
        }
    }

    /// The smallest and largest value a draw can take.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Self::Fixed(v) => (v, v),
            Self::Uniform { min, max } => (min, max),
            Self::UniformInt { int_min, int_max } => (int_min as f64, (int_max - 1) as f64),
        }
    }

    /// Checks that every draw is finite and within `[lo, hi]` (`lo_exclusive`: above `lo`).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] naming `field` otherwise, or for an empty range.
    pub fn validate(&self, field: &str, range: ValidRange) -> Result<()> {
        let (a, b) = self.bounds();
        if let Self::Uniform { min, max } = *self
            && (min > max || min.is_nan() || max.is_nan())
        {
            return Err(invalid(field, format!("{min}..{max}"), "min must not exceed max"));
        }
        if let Self::UniformInt { int_min, int_max } = *self
            && int_max <= int_min
        {
            return Err(invalid(
                field,
                format!("{int_min}..{int_max}"),
                "int_max must exceed int_min",
            ));
        }
        for v in [a, b] {
            if !range.contains(v) {
                return Err(invalid(field, v, range.reason));
            }
        }
        Ok(())
    }
}

/// The values a parameter may take, for [`Scalar::validate`].
#[derive(Debug, Clone, Copy)]
pub struct ValidRange {
    lo: f64,
    hi: f64,
    lo_exclusive: bool,
    reason: &'static str,
}

impl ValidRange {
    /// Finite and strictly positive.
    pub const POSITIVE: Self =
        Self { lo: 0.0, hi: f64::MAX, lo_exclusive: true, reason: "must be positive and finite" };
    /// Finite and not negative.
    pub const NON_NEGATIVE: Self = Self {
        lo: 0.0,
        hi: f64::MAX,
        lo_exclusive: false,
        reason: "must be non-negative and finite",
    };
    /// A fraction in `(0, 1]`.
    pub const FRACTION: Self =
        Self { lo: 0.0, hi: 1.0, lo_exclusive: true, reason: "must be a fraction in (0, 1]" };

    fn contains(&self, v: f64) -> bool {
        v.is_finite() && v <= self.hi && if self.lo_exclusive { v > self.lo } else { v >= self.lo }
    }
}

/// Checks a plain number against `range`.
///
/// # Errors
/// [`crate::Error::InvalidConfig`] naming `field`.
pub fn check(field: &str, v: f64, range: ValidRange) -> Result<()> {
    Scalar::Fixed(v).validate(field, range)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;

    use super::*;

    #[test]
    fn draws_stay_in_range_and_cover_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let u = Scalar::uniform(0.4, 1.5);
        let draws: Vec<f64> = (0..2000).map(|_| u.sample(&mut rng)).collect();
        assert!(draws.iter().all(|v| (0.4..1.5).contains(v)));
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        assert!((mean - 0.95).abs() < 0.03, "mean {mean}");
        let ints = Scalar::UniformInt { int_min: 1, int_max: 6 };
        let mut seen = [0usize; 7];
        for _ in 0..1000 {
            seen[ints.sample(&mut rng) as usize] += 1;
        }
        assert_eq!(seen[0] + seen[6], 0);
        assert!(seen[1..6].iter().all(|&c| c > 150), "{seen:?}");
    }

    #[test]
    fn validation_rejects_bad_ranges() {
        assert!(Scalar::uniform(2.0, 1.0).validate("x", ValidRange::POSITIVE).is_err());
        assert!(Scalar::uniform(0.0, 1.0).validate("x", ValidRange::POSITIVE).is_err());
        assert!(Scalar::Fixed(f64::NAN).validate("x", ValidRange::NON_NEGATIVE).is_err());
        assert!(Scalar::Fixed(1.5).validate("x", ValidRange::FRACTION).is_err());
        assert!(
            Scalar::UniformInt { int_min: 3, int_max: 3 }
                .validate("x", ValidRange::POSITIVE)
                .is_err()
        );
        let err =
            Scalar::Fixed(-1.0).validate("crop.half_size_m", ValidRange::POSITIVE).unwrap_err();
        assert!(err.to_string().contains("crop.half_size_m"), "{err}");
        assert!(Scalar::uniform(0.1, 0.4).validate("x", ValidRange::FRACTION).is_ok());
    }
}
