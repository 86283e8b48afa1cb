//! Per-point descriptors: an N × D row-major `f32` matrix.

use crate::error::{Error, Result};

/// One `dim`-dimensional descriptor per point, stored row-major (row `i` describes point `i`).
///
/// Row-major because every consumer (nearest-neighbour search, distance blocks) reads whole
/// descriptors.
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptors {
    dim: usize,
    data: Vec<f32>,
}

impl Descriptors {
    /// Wraps `data` (length `n · dim`) as `n` descriptors of `dim` values.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `dim == 0`; [`Error::LengthMismatch`] if `data.len()` is
    /// not a multiple of `dim`.
    pub fn new(dim: usize, data: Vec<f32>) -> Result<Self> {
        if dim == 0 {
            return Err(Error::InvalidParameter {
                op: "Descriptors::new",
                name: "dim",
                value: "0".into(),
                reason: "must be positive",
            });
        }
        if !data.len().is_multiple_of(dim) {
            return Err(Error::LengthMismatch {
                op: "Descriptors::new",
                what: "data",
                got: data.len(),
                expected: data.len().div_ceil(dim) * dim,
            });
        }
        Ok(Self { dim, data })
    }

    /// Number of descriptors (points).
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Whether there is no descriptor.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Dimension of each descriptor.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Descriptor `i`.
    ///
    /// # Panics
    /// If `i >= self.len()` (an indexing bug).
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// The descriptors at `indices`, in that order.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if an index is out of range.
    pub fn select(&self, indices: &[u32]) -> Result<Self> {
        let mut data = Vec::with_capacity(indices.len() * self.dim);
        for &i in indices {
            if i as usize >= self.len() {
                return Err(Error::InvalidParameter {
                    op: "Descriptors::select",
                    name: "index",
                    value: i.to_string(),
                    reason: "out of range",
                });
            }
            data.extend_from_slice(self.row(i as usize));
        }
        Ok(Self { dim: self.dim, data })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_is_checked() {
        assert!(Descriptors::new(0, vec![]).is_err());
        assert!(Descriptors::new(3, vec![0.0; 7]).is_err());
        let d = Descriptors::new(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(d.len(), 3);
        assert_eq!(d.row(1), &[3.0, 4.0]);
        assert_eq!(d.select(&[2, 0]).unwrap().as_slice(), &[5.0, 6.0, 1.0, 2.0]);
        assert!(d.select(&[3]).is_err());
    }
}
