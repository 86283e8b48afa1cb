//! The sparse voxel tensor: a sorted coordinate set, one feature row per voxel, a stride.

use std::sync::Arc;

use candle_core::Tensor;

use crate::coords::{CoordSet, VoxelCoord};
use crate::error::{Error, Result};
use crate::kernel_map::KernelMapCache;

/// Features on a sorted set of voxels.
///
/// Row `r` of `features` (`N × C`) belongs to voxel `coords().coord(r)`. The tensor stride is
/// the voxel size in finest-grid units (1 at the input, 2 after one strided convolution, …).
/// Every tensor derived from one input shares that input's [`KernelMapCache`], which is how
/// layers reuse kernel maps and how transposed convolutions find the finer coordinates.
/// Cloning is cheap (reference counts only).
#[derive(Debug, Clone)]
pub struct SparseTensor {
    coords: Arc<CoordSet>,
    features: Tensor,
    tensor_stride: u32,
    cache: Arc<KernelMapCache>,
}

impl SparseTensor {
    /// A tensor at stride 1 from voxels in any order and their features (`N × C`, same order).
    ///
    /// Rows are sorted by coordinate key, so `features` is permuted accordingly; a fresh
    /// kernel-map cache is started.
    ///
    /// # Errors
    /// [`Error::DuplicateCoordinate`], [`Error::CoordinateOutOfRange`], or
    /// [`Error::ShapeMismatch`] if `features` does not have one row per voxel.
    pub fn new(coords: &[VoxelCoord], features: Tensor) -> Result<Self> {
        let (set, order) = CoordSet::from_coords(coords)?;
        let (n, _) = features.dims2()?;
        check_rows("SparseTensor::new", set.len(), n)?;
        let is_identity = order.iter().enumerate().all(|(i, &o)| i as u32 == o);
        let features = if is_identity || n == 0 {
            features
        } else {
            let idx = Tensor::from_vec(order, n, features.device())?;
            features.index_select(&idx, 0)?
        };
        Self::from_sorted(set, features, 1, Arc::new(KernelMapCache::new()))
    }

    /// A tensor on an existing sorted set, sharing `cache`; registers `coords` as the set of
    /// `tensor_stride` in the cache if none is registered.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if the rows differ from the voxel count,
    /// [`Error::MisalignedCoordinate`] if a coordinate is not a multiple of `tensor_stride`,
    /// [`Error::Unsupported`] for stride 0.
    pub fn from_sorted(
        coords: Arc<CoordSet>,
        features: Tensor,
        tensor_stride: u32,
        cache: Arc<KernelMapCache>,
    ) -> Result<Self> {
        if tensor_stride == 0 {
            return Err(Error::Unsupported {
                op: "SparseTensor::from_sorted",
                detail: "tensor stride 0".into(),
            });
        }
        let (n, _) = features.dims2()?;
        check_rows("SparseTensor::from_sorted", coords.len(), n)?;
        if tensor_stride > 1 {
            coords.check_aligned(tensor_stride)?;
        }
        cache.register_coords(tensor_stride, Arc::clone(&coords));
        Ok(Self { coords, features, tensor_stride, cache })
    }

    /// The same voxels with other features (`N × C'`), e.g. after a BatchNorm or a sum.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if the row count differs.
    pub fn with_features(&self, features: Tensor) -> Result<Self> {
        let (n, _) = features.dims2()?;
        check_rows("SparseTensor::with_features", self.coords.len(), n)?;
        Ok(Self { features, ..self.clone() })
    }

    /// Concatenates the channels of `self` and `other` (self first), which must be on the
    /// same coordinate set (a U-Net skip connection).
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] if the coordinate sets differ.
    pub fn cat_channels(&self, other: &Self) -> Result<Self> {
        if self.coords.id() != other.coords.id() {
            return Err(Error::ShapeMismatch {
                op: "SparseTensor::cat_channels",
                detail: format!(
                    "coordinate sets differ ({} voxels at stride {} vs {} at stride {})",
                    self.len(),
                    self.tensor_stride,
                    other.len(),
                    other.tensor_stride
                ),
            });
        }
        self.with_features(Tensor::cat(&[&self.features, &other.features], 1)?)
    }

    /// The sorted voxel set.
    pub fn coords(&self) -> &Arc<CoordSet> {
        &self.coords
    }

    /// The `N × C` feature matrix.
    pub fn features(&self) -> &Tensor {
        &self.features
    }

    /// Voxel size in finest-grid units.
    pub fn tensor_stride(&self) -> u32 {
        self.tensor_stride
    }

    /// The kernel-map cache shared with every tensor derived from the same input.
    pub fn cache(&self) -> &Arc<KernelMapCache> {
        &self.cache
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.coords.len()
    }

    /// Whether there is no voxel.
    pub fn is_empty(&self) -> bool {
        self.coords.is_empty()
    }

    /// Number of feature channels.
    ///
    /// # Errors
    /// Never for tensors built by this type (features are always 2-D).
    pub fn channels(&self) -> Result<usize> {
        Ok(self.features.dims2()?.1)
    }
}

fn check_rows(op: &'static str, voxels: usize, rows: usize) -> Result<()> {
    if voxels == rows {
        Ok(())
    } else {
        Err(Error::ShapeMismatch { op, detail: format!("{voxels} voxels but {rows} feature rows") })
    }
}
