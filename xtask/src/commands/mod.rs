//! One module per command.

use std::path::{Path, PathBuf};

pub(crate) mod bench;
pub(crate) mod bench_model;
pub(crate) mod demo;
pub(crate) mod eval;
pub(crate) mod fixtures;
pub(crate) mod model_info;
pub(crate) mod pretrain;
pub(crate) mod register;
pub(crate) mod train;
pub(crate) mod udge;
pub(crate) mod udge_preview;

/// The UDGE preset a command generates pairs with (`--preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum PresetArg {
    /// Indoor RGB-D fragments.
    #[value(name = "3dmatch")]
    ThreeDMatch,
    /// Outdoor terrestrial laser scans (needs the sensor at each scan's origin).
    Eth,
    /// Indoor Kinect frames.
    Tum,
    /// Object shapes, normalised to the unit sphere.
    Modelnet,
}

impl PresetArg {
    /// The preset.
    pub(crate) fn preset(self) -> msreg_udge::presets::Preset {
        use msreg_udge::presets::Preset;
        match self {
            Self::ThreeDMatch => Preset::ThreeDMatch,
            Self::Eth => Preset::Eth,
            Self::Tum => Preset::Tum,
            Self::Modelnet => Preset::ModelNet,
        }
    }

    /// How scans are rescaled before the pre-grid: objects to the unit sphere, scenes not.
    pub(crate) fn normalization(self) -> msreg_udge::sources::Normalization {
        use msreg_udge::sources::Normalization;
        match self {
            Self::Modelnet => Normalization::UnitSphere,
            Self::ThreeDMatch | Self::Eth | Self::Tum => Normalization::None,
        }
    }
}

/// The shipped indoor model (pre-trained on synthetic shapes, UDGE-transferred to indoor
/// RGB-D scans; docs/MODELS.md): what `--descriptor msvconv` uses without `--model`.
pub(crate) const DEFAULT_MODEL: &str = "models/msvconv-indoor-w025.safetensors";

/// `--model`, or the shipped indoor model under the repository.
pub(crate) fn model_or_default(model: Option<&Path>) -> PathBuf {
    model.map_or_else(|| project_root().join(DEFAULT_MODEL), Path::to_path_buf)
}

/// The repository root: xtask lives one level below it.
pub(crate) fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}
