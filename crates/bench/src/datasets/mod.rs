//! Benchmark loaders: each turns a dataset folder into a list of evaluation pairs
//! ([`PairList`]) whose clouds are read on demand ([`load_fragment`]).
//!
//! One module per dataset family:
//!
//! - [`threedmatch`]: 3DMatch, 3DLoMatch and the ETH 4-scene set of Gojcic et al. (scene
//!   folders of fragments + `gt.log` + `gt.info`);
//! - [`fontana`]: the ETH and TUM sequences of Fontana et al.'s benchmark (`<seq>_global.txt`);
//! - [`rgbd`]: RGB-D sequences (Redwood-style `trajectory.log` folders, raw TUM RGB-D), with
//!   the depth back-projection;
//! - [`scans`]: range scans with world poses (Stanford `.conf`, `poses_world_from_scan.txt`,
//!   libpointmatcher's pose list);
//! - [`pair_list`]: an explicit list of `src tgt T_tgt_from_src.txt` lines.
//!
//! Every loader follows one rule: a file that is absent is **reported** (a [`Skipped`] entry,
//! the pair is not evaluated), a file that is present but malformed is an [`Error`]. Ground
//! truth is always `t_tgt_from_src` in f64 (`p_tgt = R p_src + t`); where a dataset gives world
//! poses, the loader derives the relative pose.

pub mod fontana;
pub mod pair_list;
pub mod rgbd;
pub mod scans;
pub mod threedmatch;

use std::path::{Path, PathBuf};

use msreg_geometry::PointCloud;
use msreg_io::read_cloud;
use nalgebra::{Isometry3, Matrix6, Point3};

use crate::error::{Error, Result};
use crate::metrics::SuccessThresholds;
use crate::perturb::PointEdit;

/// Where a fragment's points come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CloudSource {
    /// A point-cloud file any `msreg_io` reader handles.
    File(PathBuf),
    /// A 16-bit depth image, back-projected with a pinhole model.
    Depth(rgbd::DepthFrame),
}

impl CloudSource {
    /// The file the points are read from.
    pub fn path(&self) -> &Path {
        match self {
            Self::File(p) => p,
            Self::Depth(d) => &d.png,
        }
    }
}

/// One cloud of a pair: its id in the dataset, where its points come from, and a rigid
/// transform the benchmark applies to it before registration (Fontana's misplacement).
#[derive(Debug, Clone, PartialEq)]
pub struct Fragment {
    /// The fragment's id within its scene (`"12"` for `cloud_bin_12.ply`, a file name, a
    /// timestamp).
    pub id: String,
    /// Where its points come from.
    pub source: CloudSource,
    /// Applied to the points as read (`p_used = T p_file`), when the benchmark says so.
    pub t_applied: Option<Isometry3<f64>>,
    /// Changes of the points as read, in order and in the file's frame, before `t_applied`
    /// (the robustness harness's perturbations, [`crate::perturb`]); empty for a dataset's
    /// own pairs.
    pub edits: Vec<PointEdit>,
    /// Where the cloud's sensor was, in the file's frame, when the dataset says: the origin
    /// for scans stored in their sensor's frame (3DMatch fragments in their first camera's,
    /// depth frames, scan folders with a `sensors.txt` saying `origin`, as the simulators
    /// write); `None` when unknown.
    pub sensor_in_file: Option<Point3<f64>>,
}

impl Fragment {
    /// Where its sensor was, in the frame its points are used in ([`Fragment::sensor_in_file`]
    /// moved by [`Fragment::t_applied`]); `None` when unknown.
    pub fn viewpoint(&self) -> Option<Point3<f64>> {
        let sensor = self.sensor_in_file?;
        Some(self.t_applied.map_or(sensor, |t| t * sensor))
    }
}

/// One registration problem with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalPair {
    /// The scene (or sequence) the pair belongs to.
    pub scene: String,
    /// Unique within the scene: `"i_j"` for gt.log pairs, the problem id for Fontana's.
    pub pair_id: String,
    /// The cloud to move.
    pub src: Fragment,
    /// The cloud it is moved onto.
    pub tgt: Fragment,
    /// `p_tgt = t_tgt_from_src · p_src`, for the clouds as [`load_fragment`] returns them.
    pub t_tgt_from_src: Isometry3<f64>,
    /// The 6×6 information matrix of `gt.info`, when the dataset has one.
    pub information: Option<Matrix6<f64>>,
    /// Whether the fragments are consecutive (`j − i ≤ 1`): the official 3DMatch
    /// registration recall leaves those out.
    pub consecutive: bool,
}

/// Something a loader could not use, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// The scene it belongs to.
    pub scene: String,
    /// What was skipped (a pair, a scene, a file).
    pub item: String,
    /// Why (`"cloud_bin_7.ply is missing"`).
    pub reason: String,
}

/// The pairs of a dataset and what was left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PairList {
    /// Pairs whose files are all present, in the dataset's order.
    pub pairs: Vec<EvalPair>,
    /// Pairs, scenes and files left out, each with its reason.
    pub skipped: Vec<Skipped>,
}

impl PairList {
    /// Appends `other`'s pairs and skipped items.
    pub fn extend(&mut self, other: PairList) {
        self.pairs.extend(other.pairs);
        self.skipped.extend(other.skipped);
    }

    /// Records that `item` of `scene` was skipped.
    pub fn skip(&mut self, scene: &str, item: impl Into<String>, reason: impl Into<String>) {
        self.skipped.push(Skipped {
            scene: scene.to_owned(),
            item: item.into(),
            reason: reason.into(),
        });
    }
}

/// The dataset families `cargo xtask eval --dataset` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dataset {
    /// 3DMatch: the 8 test scenes, `gt.log` / `gt.info`.
    ThreeDMatch,
    /// 3DLoMatch: the same scenes, `gt_3DLoMatch.log` / `gt_3DLoMatch.info`.
    ThreeDLoMatch,
    /// ETH, Fontana et al. protocol: 8 sequences, `<seq>_global.txt`.
    Eth,
    /// ETH 4 scenes (Gojcic et al.), 3DMatch-style folders.
    Eth4,
    /// TUM RGB-D: Fontana's PCD version and raw sequences.
    Tum,
    /// Redwood-style RGB-D folders with `trajectory.log`.
    Rgbd,
    /// Range scans with world poses (Stanford `.conf`, pose lists).
    Scans,
    /// An explicit pair list file.
    Pairs,
}

impl Dataset {
    /// The name used on the command line and in cache keys.
    pub fn name(self) -> &'static str {
        match self {
            Self::ThreeDMatch => "3dmatch",
            Self::ThreeDLoMatch => "3dlomatch",
            Self::Eth => "eth",
            Self::Eth4 => "eth4",
            Self::Tum => "tum",
            Self::Rgbd => "rgbd",
            Self::Scans => "scans",
            Self::Pairs => "pairs",
        }
    }

    /// The success thresholds of the paper's protocol for this dataset: 15° / 0.3 m for the
    /// 3DMatch family, 4° / 0.15 m for ETH and TUM (and, for want of a published value, for
    /// RGB-D, scans and pair lists).
    pub fn thresholds(self) -> SuccessThresholds {
        match self {
            Self::ThreeDMatch | Self::ThreeDLoMatch => SuccessThresholds::three_dmatch(),
            Self::Eth | Self::Eth4 => SuccessThresholds::eth(),
            Self::Tum | Self::Rgbd | Self::Scans | Self::Pairs => SuccessThresholds::tum(),
        }
    }

    /// The base voxel the classical pipeline uses on this dataset, metres; `None` where the
    /// scale varies from folder to folder (scans, pair lists), so it is chosen from the data.
    pub fn default_base_voxel_m(self) -> Option<f32> {
        match self {
            Self::ThreeDMatch | Self::ThreeDLoMatch | Self::Tum | Self::Rgbd => Some(0.025),
            Self::Eth | Self::Eth4 => Some(0.04),
            Self::Scans | Self::Pairs => None,
        }
    }
}

/// Options of the loaders that need them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadOptions {
    /// RGB-D sequences and scans: pair frame `k + frame_gap` (source) with frame `k` (target).
    pub frame_gap: usize,
    /// RGB-D sequences and scans: `k` advances by this many frames.
    pub frame_stride: usize,
    /// Fontana's benchmark: read `_local.txt` (several perturbations per pair) instead of
    /// `_global.txt`.
    pub fontana_local: bool,
    /// [`Dataset::Pairs`]: the list file (its paths are relative to the root).
    pub pair_list: Option<PathBuf>,
}

impl LoadOptions {
    /// Consecutive frames, global problems, no pair list.
    pub fn standard() -> Self {
        Self { frame_gap: 1, frame_stride: 1, fontana_local: false, pair_list: None }
    }
}

/// The pairs of `dataset` under `root`.
///
/// # Errors
/// [`Error::Dataset`] if `root` is not a folder, an option is invalid or the layout is not
/// the dataset's; [`Error::Parse`] / [`Error::File`] for a malformed ground-truth file.
pub fn load(dataset: Dataset, root: &Path, options: &LoadOptions) -> Result<PairList> {
    if !root.is_dir() && dataset != Dataset::Pairs {
        return Err(Error::Dataset { path: root.to_path_buf(), message: "not a folder".into() });
    }
    if options.frame_gap == 0 || options.frame_stride == 0 {
        return Err(Error::InvalidInput {
            what: "frame_gap / frame_stride",
            reason: "must be at least 1".into(),
        });
    }
    match dataset {
        Dataset::ThreeDMatch => threedmatch::load(root, &threedmatch::Layout::three_dmatch()),
        Dataset::ThreeDLoMatch => threedmatch::load(root, &threedmatch::Layout::three_d_lo_match()),
        Dataset::Eth4 => threedmatch::load(root, &threedmatch::Layout::eth4()),
        Dataset::Eth => fontana::load(root, &fontana::ETH_SEQUENCES, options.fontana_local),
        Dataset::Tum => {
            let mut list = fontana::load(root, &fontana::TUM_SEQUENCES, options.fontana_local)?;
            list.extend(rgbd::load_tum_raw(root, options)?);
            Ok(list)
        }
        Dataset::Rgbd => rgbd::load_redwood(root, options),
        Dataset::Scans => scans::load(root, options),
        Dataset::Pairs => {
            let list = options.pair_list.as_deref().ok_or_else(|| Error::InvalidInput {
                what: "pair_list",
                reason: "the `pairs` dataset needs a pair list file".into(),
            })?;
            pair_list::load(root, list)
        }
    }
}

/// Reads a fragment's points and applies its [`Fragment::edits`], then its
/// [`Fragment::t_applied`].
///
/// # Errors
/// [`Error::File`] if the file cannot be read or parsed; [`Error::Dataset`] for a depth
/// image that is not 16-bit or has no valid pixel; [`Error::InvalidInput`] if an edit leaves
/// no point.
pub fn load_fragment(fragment: &Fragment) -> Result<PointCloud> {
    let mut cloud = match &fragment.source {
        CloudSource::File(path) => read_cloud(path)?,
        CloudSource::Depth(frame) => frame.back_project()?,
    };
    for edit in &fragment.edits {
        cloud = edit.apply(&cloud)?;
    }
    Ok(match &fragment.t_applied {
        Some(t) => cloud.transformed(t),
        None => cloud,
    })
}

/// The first run of ASCII digits in a file name (3DMatch's fragment id rule:
/// `cloud_bin_12.ply` → 12).
pub(crate) fn first_integer(name: &str) -> Option<usize> {
    let start = name.find(|c: char| c.is_ascii_digit())?;
    let digits: String = name[start..].chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// The entries of `dir` that are files, sorted by name (an absent folder has none).
pub(crate) fn sorted_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => return Err(Error::Io { path: dir.to_path_buf(), source }),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
        let path = entry.path();
        if path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// The sub-folders of `dir`, sorted by name.
pub(crate) fn sorted_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries =
        std::fs::read_dir(dir).map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
    let mut dirs = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
        if entry.path().is_dir() {
            dirs.push(entry.path());
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The last component of `path` as text (the scene name of a folder).
pub(crate) fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into())
}

/// Reads a text file.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragment_ids_are_the_first_integer() {
        assert_eq!(first_integer("cloud_bin_12.ply"), Some(12));
        assert_eq!(first_integer("Hokuyo_7.ply"), Some(7));
        assert_eq!(first_integer("s3_cloud_bin_4.ply"), Some(3));
        assert_eq!(first_integer("cloud.ply"), None);
    }

    #[test]
    fn a_missing_root_and_bad_options_are_errors() {
        let o = LoadOptions::standard();
        assert!(load(Dataset::ThreeDMatch, Path::new("/nonexistent/msreg"), &o).is_err());
        let bad = LoadOptions { frame_gap: 0, ..LoadOptions::standard() };
        assert!(load(Dataset::Rgbd, &std::env::temp_dir(), &bad).is_err());
        assert!(load(Dataset::Pairs, &std::env::temp_dir(), &o).is_err());
    }
}
