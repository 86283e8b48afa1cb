//! The descriptor chosen at run time (`--descriptor`), behind the
//! [`DescriptorExtractor`] port: one enum arm per adapter (FPFH, the learned MS-SVConv from
//! `msreg-model`), so a new descriptor is one arm in [`AnyDescriptor`] and one in
//! [`AnyDescriptor::new`].

use std::path::PathBuf;

use msreg_geometry::fpfh::Fpfh;
use msreg_geometry::ports::DescriptorExtractor;
use msreg_geometry::{Descriptors, PointCloud};
use msreg_model::MsSvConvExtractor;

use crate::pipeline::fpfh;
use crate::{PipelineConfig, Result};

/// The descriptors by name, as every command's `--descriptor` takes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum DescriptorKind {
    /// Fast Point Feature Histograms (33-d).
    #[default]
    Fpfh,
    /// The learned MS-SVConv descriptor (32-d), from a model file.
    Msvconv,
}

impl DescriptorKind {
    /// The CLI name (`fpfh`, `msvconv`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fpfh => "fpfh",
            Self::Msvconv => "msvconv",
        }
    }
}

/// What the user asked for.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum DescriptorChoice {
    /// FPFH at the pipeline's FPFH voxel.
    #[default]
    Fpfh,
    /// The learned MS-SVConv descriptor with weights from `model`.
    Msvconv {
        /// The weights file.
        model: PathBuf,
    },
}

impl DescriptorChoice {
    /// Which kind of descriptor.
    pub fn kind(&self) -> DescriptorKind {
        match self {
            Self::Fpfh => DescriptorKind::Fpfh,
            Self::Msvconv { .. } => DescriptorKind::Msvconv,
        }
    }

    /// The CLI name.
    pub fn name(&self) -> &'static str {
        self.kind().name()
    }

    /// The weights file of a learned descriptor.
    pub fn model(&self) -> Option<&std::path::Path> {
        match self {
            Self::Fpfh => None,
            Self::Msvconv { model } => Some(model),
        }
    }

    /// A label naming the method in file names and legends: `fpfh`, or the model file's stem
    /// (prefixed with `msvconv-` unless it starts with it) so that runs of two models keep
    /// apart.
    pub fn label(&self) -> String {
        match self.model().and_then(|m| m.file_stem()) {
            Some(stem) if stem.to_string_lossy().starts_with(self.name()) => {
                stem.to_string_lossy().into_owned()
            }
            Some(stem) => format!("{}-{}", self.name(), stem.to_string_lossy()),
            None => self.name().to_owned(),
        }
    }
}

/// A descriptor extractor chosen at run time.
#[derive(Debug, Clone)]
pub enum AnyDescriptor {
    /// Fast Point Feature Histograms (33-d), configured by the classical pipeline.
    Fpfh(Fpfh),
    /// The learned MS-SVConv descriptor (boxed: the network is large), with the model file
    /// it came from.
    MsSvConv(Box<MsSvConvExtractor>, PathBuf),
}

impl AnyDescriptor {
    /// The extractor `choice` names: FPFH with the parameters `config` derives (radius 5
    /// FPFH voxels), MS-SVConv on the grids of its model file.
    ///
    /// # Errors
    /// For an invalid configuration or a model file that cannot be loaded.
    pub fn new(choice: &DescriptorChoice, config: &PipelineConfig) -> Result<Self> {
        config.check()?;
        match choice {
            DescriptorChoice::Fpfh => Ok(Self::Fpfh(fpfh(config))),
            DescriptorChoice::Msvconv { model } => {
                let (extractor, _) = MsSvConvExtractor::from_file(model)?;
                Ok(Self::MsSvConv(Box::new(extractor), model.clone()))
            }
        }
    }

    /// The same descriptor for data at `config`'s base voxel: FPFH re-derived from it,
    /// MS-SVConv with its finest grid at the base voxel and the others in the model's ratios
    /// (the weights are shared, not reloaded).
    ///
    /// # Errors
    /// For an invalid configuration.
    pub fn at_base_voxel(&self, config: &PipelineConfig) -> Result<Self> {
        config.check()?;
        match self {
            Self::Fpfh(_) => Ok(Self::Fpfh(fpfh(config))),
            Self::MsSvConv(m, path) => {
                let m = m.with_finest_grid(f64::from(config.base_voxel_m))?;
                Ok(Self::MsSvConv(Box::new(m), path.clone()))
            }
        }
    }

    /// The learned descriptor's finest grid, metres (`None` for FPFH).
    pub fn finest_grid_m(&self) -> Option<f64> {
        match self {
            Self::Fpfh(_) => None,
            Self::MsSvConv(m, _) => Some(m.model().config().grid_sizes_m[0]),
        }
    }

    /// The descriptor's name and every parameter that changes its output, as one stable
    /// string (part of the descriptor cache key).
    pub fn fingerprint(&self) -> String {
        match self {
            Self::Fpfh(f) => format!(
                "fpfh(radius_m={:?},max_neighbors={})",
                f.config().radius_m,
                f.config().max_neighbors
            ),
            Self::MsSvConv(m, path) => {
                let c = m.model().config();
                let modified = std::fs::metadata(path).and_then(|m| m.modified()).ok();
                format!(
                    "msvconv(model={path:?},modified={modified:?},name={},grids_m={:?})",
                    c.name, c.grid_sizes_m
                )
            }
        }
    }
}

/// The error of any descriptor adapter, type-erased (each adapter keeps its own enum).
#[derive(Debug)]
pub struct DescriptorError(Box<dyn std::error::Error + Send + Sync>);

impl std::fmt::Display for DescriptorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for DescriptorError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

impl DescriptorExtractor for AnyDescriptor {
    type Error = DescriptorError;

    fn name(&self) -> &str {
        match self {
            Self::Fpfh(f) => f.name(),
            Self::MsSvConv(m, _) => m.name(),
        }
    }

    fn describe(&self, cloud: &PointCloud) -> Result<Descriptors, Self::Error> {
        match self {
            Self::Fpfh(f) => f.describe(cloud).map_err(|e| DescriptorError(Box::new(e))),
            Self::MsSvConv(m, _) => m.describe(cloud).map_err(|e| DescriptorError(Box::new(e))),
        }
    }

    fn describe_points(
        &self,
        cloud: &PointCloud,
        at: &[u32],
    ) -> Option<Result<Descriptors, Self::Error>> {
        let described = match self {
            Self::Fpfh(f) => {
                f.describe_points(cloud, at)?.map_err(|e| DescriptorError(Box::new(e)))
            }
            Self::MsSvConv(m, _) => {
                m.describe_points(cloud, at)?.map_err(|e| DescriptorError(Box::new(e)))
            }
        };
        Some(described)
    }

    fn reads_normals(&self) -> bool {
        match self {
            Self::Fpfh(f) => f.reads_normals(),
            Self::MsSvConv(m, _) => m.reads_normals(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_model_is_a_clear_error_and_fpfh_has_a_stable_fingerprint() {
        let config = PipelineConfig::for_base_voxel(0.025, 0);
        let err = AnyDescriptor::new(&DescriptorChoice::Msvconv { model: "m.bin".into() }, &config)
            .unwrap_err()
            .to_string();
        assert!(err.contains("m.bin"), "{err}");
        let fpfh = AnyDescriptor::new(&DescriptorChoice::Fpfh, &config).unwrap();
        assert_eq!(fpfh.name(), "fpfh");
        assert_eq!(fpfh.fingerprint(), "fpfh(radius_m=0.25,max_neighbors=100)");
    }
}
