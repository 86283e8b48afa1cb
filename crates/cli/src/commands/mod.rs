//! One module per command.

use std::path::{Path, PathBuf};

pub(crate) mod demo;
pub(crate) mod estimator_args;
pub(crate) mod eval;
pub(crate) mod model_info;
pub(crate) mod pretrain;
pub(crate) mod register;
pub(crate) mod scale_correction;
pub(crate) mod simulate_rooms;
pub(crate) mod simulate_scans;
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

/// The shipped general model (learned on rotation-invariant multi-scale FPFH inputs, held out
/// on every pair of docs/RESULTS.md; docs/MODELS.md, run K's step 9062 with its correction
/// scaled by 0.5): what `--descriptor msvconv` uses
/// without `--model`, for rooms, objects and outdoor scans at the user's `--voxel`.
pub(crate) const DEFAULT_MODEL: &str = "msvconv-general-hist.safetensors";

/// `--model`, or the shipped general model from the first of these folders that has it
/// (README, "Installing the msreg command"):
/// 1. `$MSREG_MODELS`;
/// 2. `share/msreg/models` beside the binary's `bin/` folder (an install prefix);
/// 3. `models/` of the checkout the binary was built from.
///
/// When none has it, the checkout's path, so that the error names a file to look for.
pub(crate) fn model_or_default(model: Option<&Path>) -> PathBuf {
    if let Some(model) = model {
        return model.to_path_buf();
    }
    let from_env = std::env::var_os("MSREG_MODELS").map(PathBuf::from);
    let beside_binary = std::env::current_exe()
        .ok()
        .and_then(|exe| Some(exe.parent()?.parent()?.join("share/msreg/models")));
    let checkout = project_root().join("models");
    [from_env, beside_binary]
        .into_iter()
        .flatten()
        .map(|dir| dir.join(DEFAULT_MODEL))
        .find(|path| path.is_file())
        .unwrap_or_else(|| checkout.join(DEFAULT_MODEL))
}

/// The repository root of the checkout this crate was built from (two levels above it):
/// where `demo` finds `../shared/data` and writes `target/demo`.
pub(crate) fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}
