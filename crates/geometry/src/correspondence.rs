//! Correspondences between a source and a target cloud, and the matched points an estimator
//! consumes.

use nalgebra::Point3;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};

/// A putative match: point `src` of the source cloud corresponds to point `tgt` of the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Correspondence {
    /// Index into the source cloud.
    pub src: u32,
    /// Index into the target cloud.
    pub tgt: u32,
}

/// Column-aligned matched points (`src[k]` ↔ `tgt[k]`) in f64, the input of every
/// [`crate::ports::RobustEstimator`].
///
/// Invariants, held from construction so that estimators need not check them: both sides
/// have the same length, at most `u32::MAX` matches (inlier lists are `u32` indices), and
/// every coordinate is finite.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MatchedPoints {
    src: Vec<Point3<f64>>,
    tgt: Vec<Point3<f64>>,
}

impl MatchedPoints {
    /// Pairs `src[k]` with `tgt[k]`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] if the sides differ in length, [`Error::InvalidParameter`]
    /// for a non-finite coordinate or more than `u32::MAX` matches.
    pub fn new(src: Vec<Point3<f64>>, tgt: Vec<Point3<f64>>) -> Result<Self> {
        const OP: &str = "MatchedPoints::new";
        if src.len() != tgt.len() {
            return Err(Error::LengthMismatch {
                op: OP,
                what: "tgt",
                got: tgt.len(),
                expected: src.len(),
            });
        }
        check_invariants(OP, &src, &tgt)?;
        Ok(Self { src, tgt })
    }

    /// Looks the correspondences up in the two clouds.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if an index is out of range of its cloud.
    pub fn from_correspondences(
        src: &PointCloud,
        tgt: &PointCloud,
        correspondences: &[Correspondence],
    ) -> Result<Self> {
        let out_of_range = |value: u32| Error::InvalidParameter {
            op: "MatchedPoints::from_correspondences",
            name: "correspondence index",
            value: value.to_string(),
            reason: "out of range of its cloud",
        };
        let mut s = Vec::with_capacity(correspondences.len());
        let mut t = Vec::with_capacity(correspondences.len());
        for c in correspondences {
            let ps = src.positions().get(c.src as usize).ok_or_else(|| out_of_range(c.src))?;
            let pt = tgt.positions().get(c.tgt as usize).ok_or_else(|| out_of_range(c.tgt))?;
            s.push(ps.cast::<f64>());
            t.push(pt.cast::<f64>());
        }
        check_invariants("MatchedPoints::from_correspondences", &s, &t)?;
        Ok(Self { src: s, tgt: t })
    }

    /// Number of matches.
    pub fn len(&self) -> usize {
        self.src.len()
    }

    /// Whether there is no match.
    pub fn is_empty(&self) -> bool {
        self.src.is_empty()
    }

    /// Source side.
    pub fn src(&self) -> &[Point3<f64>] {
        &self.src
    }

    /// Target side.
    pub fn tgt(&self) -> &[Point3<f64>] {
        &self.tgt
    }

    /// The same matches with source and target exchanged.
    pub fn swapped(&self) -> Self {
        Self { src: self.tgt.clone(), tgt: self.src.clone() }
    }

    /// The matches at `indices`, in that order.
    ///
    /// # Panics
    /// If an index is out of range (an indexing bug).
    pub fn subset(&self, indices: &[usize]) -> Self {
        Self {
            src: indices.iter().map(|&i| self.src[i]).collect(),
            tgt: indices.iter().map(|&i| self.tgt[i]).collect(),
        }
    }
}

/// At most `u32::MAX` matches, every coordinate finite.
fn check_invariants(op: &'static str, src: &[Point3<f64>], tgt: &[Point3<f64>]) -> Result<()> {
    if u32::try_from(src.len()).is_err() {
        return Err(Error::InvalidParameter {
            op,
            name: "number of matches",
            value: src.len().to_string(),
            reason: "inlier indices are u32: at most u32::MAX matches",
        });
    }
    if let Some(bad) = src.iter().chain(tgt).find(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidParameter {
            op,
            name: "point",
            value: format!("{:?}", bad.coords.as_slice()),
            reason: "every coordinate must be finite",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_and_indices_are_checked() {
        assert!(MatchedPoints::new(vec![Point3::origin()], vec![]).is_err());
        let a = PointCloud::new(vec![Point3::new(1.0, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)]);
        let b = PointCloud::new(vec![Point3::new(0.0, 1.0, 0.0)]);
        let m = MatchedPoints::from_correspondences(&a, &b, &[Correspondence { src: 1, tgt: 0 }])
            .unwrap();
        assert_eq!(m.src()[0], Point3::new(2.0, 0.0, 0.0));
        assert_eq!(m.swapped().src()[0], Point3::new(0.0, 1.0, 0.0));
        assert!(
            MatchedPoints::from_correspondences(&a, &b, &[Correspondence { src: 0, tgt: 1 }])
                .is_err()
        );
    }

    #[test]
    fn non_finite_points_never_make_matches() {
        let bad = Point3::new(0.0, f64::NAN, 0.0);
        let err = MatchedPoints::new(vec![bad], vec![Point3::origin()]).unwrap_err();
        assert!(err.to_string().contains("finite"), "{err}");
        assert!(
            MatchedPoints::new(vec![Point3::origin()], vec![Point3::new(f64::INFINITY, 0.0, 0.0)])
                .is_err()
        );
        let a = PointCloud::new(vec![Point3::new(f32::NAN, 0.0, 0.0)]);
        let b = PointCloud::new(vec![Point3::origin()]);
        let c = [Correspondence { src: 0, tgt: 0 }];
        assert!(MatchedPoints::from_correspondences(&a, &b, &c).is_err());
    }
}
