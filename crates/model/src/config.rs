//! Model configurations: the TOML files under `configs/model/` and the channel plan they imply.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::fpfh_input::FPFH_INPUT_DIM;

/// One MS-SVConv configuration (SPEC §1.1): which grids, shared or independent U-Nets, and a
/// width multiplier for CPU-sized models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// A name for reports, e.g. the reference's `MS_SVCONV_B2cm_X2_3head`.
    pub name: String,
    /// Voxel edge of each head in metres, strictly increasing (the heads' outputs are
    /// concatenated in this order). One entry per head: S = `grid_sizes_m.len()`.
    pub grid_sizes_m: Vec<f64>,
    /// One U-Net (and post-MLP) for every head (`true`, `MS_SparseConv3d_Shared`) or one per
    /// head (`false`, `MS_SparseConv3d`).
    #[serde(default = "default_shared")]
    pub shared_weights: bool,
    /// Multiplies every U-Net channel count (1.0 is the paper's network); the descriptor
    /// stays `descriptor_dim`-dimensional.
    #[serde(default = "default_width")]
    pub width: f64,
    /// Length of the output descriptor (32 in the paper).
    #[serde(default = "default_descriptor_dim")]
    pub descriptor_dim: usize,
    /// Rotation-invariant point inputs beside the heads (a departure from the paper,
    /// docs/model.md): each point's FPFH, fed to the fusion MLP. Absent in the paper's
    /// configuration and in every model file written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fpfh_input: Option<FpfhInput>,
}

/// How the FPFH input of [`ModelConfig::fpfh_input`] is computed from a cloud's points, in
/// units of the finest grid (so it follows `--voxel` as the heads do): the cloud voxelised
/// at `grid_factor` finest grids, normals within `normal_radius_voxels` of those voxels,
/// oriented consistently over the surface (frame-independent), FPFH within
/// `feature_radius_voxels` (100 neighbours), each point given its voxel's histogram.
/// The defaults are the classical recipe's at the base voxel (FPFH at 2 base voxels, normals
/// from 2 FPFH voxels, features from 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FpfhInput {
    /// The FPFH voxel, in finest grids.
    #[serde(default = "default_fpfh_grid_factor")]
    pub grid_factor: f64,
    /// Normal radius, in FPFH voxels.
    #[serde(default = "default_normal_radius_voxels")]
    pub normal_radius_voxels: f64,
    /// Feature radius, in FPFH voxels.
    #[serde(default = "default_feature_radius_voxels")]
    pub feature_radius_voxels: f64,
    /// Also carry the histogram past the network: the descriptor is
    /// `normalize(S(h) + h·Δᵀ + g · normalize(fusion))`, with `S(h)` the input's first
    /// `descriptor_dim` bins and `Δ`, `g` learned from zero, so a network given this input
    /// starts by describing with the histogram itself and learns what the multi-scale
    /// context adds (a ReZero gate on the learned branch).
    #[serde(default)]
    pub skip: bool,
    /// Give each point the inverse-distance blend of its 4 nearest FPFH voxels' rows
    /// (renormalised) instead of its own voxel's, so that neighbours within one voxel do
    /// not share one input (ties that the contrastive loss's hardest negatives fall on).
    #[serde(default)]
    pub interpolate: bool,
    /// With `skip`: bound the learned branch's weight to `(−b, b)` (the gate enters as
    /// `b · tanh(g / b)`), so that it can refine the unit-length histogram but never
    /// outweigh it; `None` leaves the gate free.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate_bound: Option<f64>,
    /// Compute a histogram at every grid of the model, not only the finest (each grid
    /// voxelised at `grid_factor` times itself, the radii in its voxels): `S ×
    /// FPFH_INPUT_DIM` input columns, the finest first, the multi-scale context of MS-SVConv
    /// in a rotation-invariant form. The skip's `S(h)` still reads the finest histogram.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub per_grid: bool,
    /// The learned branch reads the histograms alone: the network holds and runs no U-Net,
    /// so every part of the descriptor is a function of rotation-invariant inputs.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub histogram_only: bool,
}

impl Default for FpfhInput {
    fn default() -> Self {
        Self {
            grid_factor: default_fpfh_grid_factor(),
            normal_radius_voxels: default_normal_radius_voxels(),
            feature_radius_voxels: default_feature_radius_voxels(),
            skip: false,
            interpolate: false,
            gate_bound: None,
            per_grid: false,
            histogram_only: false,
        }
    }
}

fn default_fpfh_grid_factor() -> f64 {
    2.0
}
fn default_normal_radius_voxels() -> f64 {
    2.0
}
fn default_feature_radius_voxels() -> f64 {
    5.0
}

fn default_shared() -> bool {
    true
}
fn default_width() -> f64 {
    1.0
}
fn default_descriptor_dim() -> usize {
    32
}

/// The channel counts of one sparse U-Net (SPEC §1.3 layer table), already multiplied by the
/// width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnetChannels {
    /// Output channels of the encoder levels D0..D3 (paper: 32, 64, 128, 256).
    pub encoder: [usize; 4],
    /// Output channels of every decoder level U0..U3 (paper: 64).
    pub decoder: usize,
}

impl UnetChannels {
    /// The paper's channels scaled by `width`, each rounded and at least 1.
    pub fn for_width(width: f64) -> Self {
        let scale = |c: usize| ((c as f64 * width).round() as usize).max(1);
        Self { encoder: [32, 64, 128, 256].map(scale), decoder: scale(64) }
    }
}

impl ModelConfig {
    /// The paper's `MS_SVCONV_B{base}cm_X2_{heads}head` (grids `base·2^k`), shared weights,
    /// full width.
    pub fn paper(base_grid_m: f64, heads: usize) -> Self {
        let grids: Vec<f64> = (0..heads).map(|k| base_grid_m * f64::from(1u32 << k)).collect();
        let cm = (base_grid_m * 100.0).round();
        Self {
            name: format!("MS_SVCONV_B{cm}cm_X2_{heads}head"),
            grid_sizes_m: grids,
            shared_weights: true,
            width: 1.0,
            descriptor_dim: 32,
            fpfh_input: None,
        }
    }

    /// Reads and validates a TOML configuration.
    ///
    /// # Errors
    /// [`Error::Io`], [`Error::ConfigParse`] (unknown or mistyped fields included) or
    /// [`Error::Config`] from [`Self::validate`].
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        let config: Self = toml::from_str(&text)
            .map_err(|source| Error::ConfigParse { path: path.to_path_buf(), source })?;
        config.validate()?;
        Ok(config)
    }

    /// Parses and validates a TOML string (e.g. a model file's embedded configuration).
    ///
    /// # Errors
    /// [`Error::Config`] for a parse error or an invalid value.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let config: Self =
            toml::from_str(text).map_err(|e| Error::Config(format!("cannot parse: {e}")))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML (what [`Self::from_toml_str`] reads back).
    ///
    /// # Errors
    /// Never for a valid configuration.
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Config(format!("cannot serialise: {e}")))
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad value: no grid, a grid that is not finite and
    /// positive, grids not strictly increasing, a width that is not finite and positive, a
    /// zero descriptor length.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(format!("{}: {m}", self.name)));
        if self.grid_sizes_m.is_empty() {
            return bad("grid_sizes_m is empty; a model needs at least one head".into());
        }
        if let Some(g) = self.grid_sizes_m.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
            return bad(format!("grid size {g} m is not a positive finite number"));
        }
        if self.grid_sizes_m.windows(2).any(|w| w[1] <= w[0]) {
            return bad(format!("grid_sizes_m {:?} must increase strictly", self.grid_sizes_m));
        }
        if !(self.width.is_finite() && self.width > 0.0) {
            return bad(format!("width {} is not a positive finite number", self.width));
        }
        if self.descriptor_dim == 0 {
            return bad("descriptor_dim is 0".into());
        }
        if let Some(f) = &self.fpfh_input {
            let lengths = [
                ("grid_factor", f.grid_factor),
                ("normal_radius_voxels", f.normal_radius_voxels),
                ("feature_radius_voxels", f.feature_radius_voxels),
            ];
            if let Some((name, v)) = lengths.into_iter().find(|(_, v)| !(v.is_finite() && *v > 0.0))
            {
                return bad(format!("fpfh_input.{name} {v} is not a positive finite number"));
            }
            if let Some(b) = f.gate_bound.filter(|b| !(b.is_finite() && *b > 0.0)) {
                return bad(format!("fpfh_input.gate_bound {b} is not a positive finite number"));
            }
        }
        Ok(())
    }

    /// Number of heads S.
    pub fn num_heads(&self) -> usize {
        self.grid_sizes_m.len()
    }

    /// Columns of the FPFH input: one histogram, or one per grid with
    /// [`FpfhInput::per_grid`]; 0 without the input.
    pub fn fpfh_columns(&self) -> usize {
        match &self.fpfh_input {
            Some(f) if f.per_grid => self.num_heads() * FPFH_INPUT_DIM,
            Some(_) => FPFH_INPUT_DIM,
            None => 0,
        }
    }

    /// Whether the network runs U-Net heads (all but [`FpfhInput::histogram_only`] do).
    pub fn has_unet(&self) -> bool {
        !self.fpfh_input.is_some_and(|f| f.histogram_only)
    }

    /// The U-Net channel plan for this width.
    pub fn channels(&self) -> UnetChannels {
        UnetChannels::for_width(self.width)
    }

    /// This configuration with its grids rescaled so that the finest is `finest_m`, the
    /// others keeping their ratios (a `--voxel` for data at another resolution).
    ///
    /// # Errors
    /// [`Error::Config`] if `finest_m` is not a positive length.
    pub fn with_finest_grid(&self, finest_m: f64) -> Result<Self> {
        let scale = finest_m / self.grid_sizes_m[0];
        self.with_grids(self.grid_sizes_m.iter().map(|g| g * scale).collect())
    }

    /// This configuration with other grids (e.g. `--voxel` at inference; the weights do not
    /// depend on the grids, SPEC §2.3).
    ///
    /// # Errors
    /// [`Error::Config`] if the number of grids changes or the new grids are invalid.
    pub fn with_grids(&self, grid_sizes_m: Vec<f64>) -> Result<Self> {
        if grid_sizes_m.len() != self.num_heads() {
            return Err(Error::Config(format!(
                "{}: {} grids given for a {}-head model",
                self.name,
                grid_sizes_m.len(),
                self.num_heads()
            )));
        }
        let config = Self { grid_sizes_m, ..self.clone() };
        config.validate()?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_names_and_grids() {
        let c = ModelConfig::paper(0.02, 3);
        assert_eq!(c.name, "MS_SVCONV_B2cm_X2_3head");
        assert_eq!(c.grid_sizes_m, vec![0.02, 0.04, 0.08]);
        c.validate().unwrap();
    }

    #[test]
    fn width_scales_channels() {
        assert_eq!(UnetChannels::for_width(1.0).encoder, [32, 64, 128, 256]);
        let half = UnetChannels::for_width(0.5);
        assert_eq!((half.encoder, half.decoder), ([16, 32, 64, 128], 32));
        assert_eq!(UnetChannels::for_width(0.001).encoder, [1, 1, 1, 1]);
    }

    #[test]
    fn bad_configs_are_rejected_with_the_value() {
        let base = ModelConfig::paper(0.02, 3);
        for (config, needle) in [
            (ModelConfig { grid_sizes_m: vec![], ..base.clone() }, "at least one head"),
            (ModelConfig { grid_sizes_m: vec![0.02, -0.04], ..base.clone() }, "-0.04"),
            (ModelConfig { grid_sizes_m: vec![0.04, 0.02], ..base.clone() }, "increase"),
            (ModelConfig { width: 0.0, ..base.clone() }, "width 0"),
            (ModelConfig { width: f64::NAN, ..base.clone() }, "width NaN"),
            (ModelConfig { descriptor_dim: 0, ..base.clone() }, "descriptor_dim"),
            (
                ModelConfig {
                    fpfh_input: Some(FpfhInput { grid_factor: 0.0, ..FpfhInput::default() }),
                    ..base.clone()
                },
                "fpfh_input.grid_factor 0",
            ),
            (
                ModelConfig {
                    fpfh_input: Some(FpfhInput { gate_bound: Some(-1.0), ..FpfhInput::default() }),
                    ..base.clone()
                },
                "fpfh_input.gate_bound -1",
            ),
        ] {
            let err = config.validate().unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
        assert!(base.with_grids(vec![0.1]).is_err());
        assert_eq!(base.with_grids(vec![0.1, 0.2, 0.4]).unwrap().grid_sizes_m[2], 0.4);
    }

    #[test]
    fn toml_round_trip_and_unknown_fields() {
        let c = ModelConfig { width: 0.25, ..ModelConfig::paper(0.04, 2) };
        let text = c.to_toml_string().unwrap();
        assert_eq!(ModelConfig::from_toml_str(&text).unwrap(), c);
        let err = ModelConfig::from_toml_str(&format!("{text}\nwidht = 2.0\n")).unwrap_err();
        assert!(err.to_string().contains("widht"), "{err}");
        // A configuration without FPFH input is written as before it existed.
        assert!(!text.contains("fpfh"), "{text}");
        let with = ModelConfig { fpfh_input: Some(FpfhInput::default()), ..c };
        let text = with.to_toml_string().unwrap();
        assert_eq!(ModelConfig::from_toml_str(&text).unwrap(), with);
    }
}
