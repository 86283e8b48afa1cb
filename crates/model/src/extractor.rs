//! The learned descriptor behind the [`DescriptorExtractor`] port.

use std::path::Path;

use candle_core::Device;
use msreg_geometry::ports::DescriptorExtractor;
use msreg_geometry::{Descriptors, PointCloud};

use crate::error::{Error, Result};
use crate::model_file::{ModelFile, load_for_inference};
use crate::network::MsSvConv;

/// MS-SVConv descriptors in evaluation mode: one L2-normalised descriptor per input point.
#[derive(Debug, Clone)]
pub struct MsSvConvExtractor {
    model: MsSvConv,
}

impl MsSvConvExtractor {
    /// Wraps a network (its BatchNorms are used with their running statistics).
    pub fn new(model: MsSvConv) -> Self {
        Self { model }
    }

    /// Loads a model file for inference on the CPU, on the file's grids.
    ///
    /// # Errors
    /// Those of [`load_for_inference`].
    pub fn from_file(path: &Path) -> Result<(Self, ModelFile)> {
        let (model, file) = load_for_inference(path, &Device::Cpu)?;
        Ok((Self::new(model), file))
    }

    /// The same network on grids rescaled so that the finest is `finest_m`.
    ///
    /// # Errors
    /// [`Error::Config`] if `finest_m` is not a positive length.
    pub fn with_finest_grid(&self, finest_m: f64) -> Result<Self> {
        Ok(Self::new(self.model.with_finest_grid(finest_m)?))
    }

    /// The network.
    pub fn model(&self) -> &MsSvConv {
        &self.model
    }
}

impl DescriptorExtractor for MsSvConvExtractor {
    type Error = Error;

    fn name(&self) -> &str {
        "msvconv"
    }

    /// # Errors
    /// [`Error::Input`] for an empty cloud or a non-finite point.
    fn describe(&self, cloud: &PointCloud) -> Result<Descriptors> {
        if cloud.is_empty() {
            return Err(Error::Input("cannot describe an empty cloud".into()));
        }
        let features = self.model.forward_t(&[cloud.positions()], false)?;
        to_descriptors(&features)
    }

    /// A model without a U-Net describes each point from its own FPFH inputs, so it
    /// describes the points asked for only; one with a U-Net answers `None`.
    ///
    /// # Errors
    /// [`Error::Input`] for an empty cloud, a non-finite point or an index past the cloud.
    fn describe_points(&self, cloud: &PointCloud, at: &[u32]) -> Option<Result<Descriptors>> {
        if self.model.config().has_unet() {
            return None;
        }
        if cloud.is_empty() {
            return Some(Err(Error::Input("cannot describe an empty cloud".into())));
        }
        Some(self.model.forward_at(cloud.positions(), at).and_then(|f| to_descriptors(&f)))
    }

    /// `false`: the network reads positions only (its FPFH inputs estimate their own normals
    /// on their own grids).
    fn reads_normals(&self) -> bool {
        false
    }
}

/// The rows of an `N × dim` feature tensor as descriptors.
fn to_descriptors(features: &candle_core::Tensor) -> Result<Descriptors> {
    let dim = features.dims2()?.1;
    let data = features.flatten_all()?.to_vec1::<f32>()?;
    Ok(Descriptors::new(dim, data)?)
}
