//! Held-out discipline (issue #20): the fixed train / validation / test split of a data
//! folder (`configs/splits/*.toml`) and the check that an evaluated pair is not made of scans a
//! model trained on.
//!
//! A split file names glob patterns relative to the data folder in four groups, `train`,
//! `validation`, `test` and `excluded` (test objects in another form, never trained on).
//! `excluded` wins over `train`; a file that two other groups both match is an error, so a
//! scan cannot be trained on and reported at once.
//!
//! [`TrainingScans`] reads a model's provenance list (`training_data`): the scan files as the
//! training command was given them, and depth frames as the `udge` command's back-projected
//! copies (`<frames dir>/<last three components of the PNG path joined by '-'>.ply`, see
//! [`frame_stem`]).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::datasets::{CloudSource, EvalPair, Fragment};
use crate::error::{Error, Result};

/// The group of a split a file belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SplitGroup {
    /// May be trained on.
    Train,
    /// Validates runs and chooses recipes; not reported.
    Validation,
    /// Held out: the reported figures.
    Test,
    /// Never trained on (a test object in another form), not a test pair either.
    Excluded,
}

impl SplitGroup {
    /// The group's key in the split file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::Validation => "validation",
            Self::Test => "test",
            Self::Excluded => "excluded",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SplitFile {
    name: String,
    #[serde(default)]
    train: Vec<String>,
    #[serde(default)]
    validation: Vec<String>,
    #[serde(default)]
    test: Vec<String>,
    #[serde(default)]
    excluded: Vec<String>,
}

/// A split resolved against a data folder: every matching file, by canonical path.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// The split's name (`shared-data-v1`).
    pub name: String,
    /// `(canonical path, group)`, sorted by path.
    files: Vec<(PathBuf, SplitGroup)>,
}

impl Split {
    /// Reads the split file `path` and expands its patterns under `data_root`.
    ///
    /// # Errors
    /// [`Error::Io`] / [`Error::Parse`] for an unreadable or malformed file or pattern;
    /// [`Error::InvalidInput`] for a file two groups claim (other than `excluded` over
    /// `train`).
    pub fn load(path: &Path, data_root: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Self::from_toml(&text, path, data_root)
    }

    /// [`Split::load`] on the text of a split file (`path` names it in errors).
    ///
    /// # Errors
    /// As [`Split::load`].
    pub fn from_toml(text: &str, path: &Path, data_root: &Path) -> Result<Self> {
        let parse = |message: String| Error::Parse { path: path.to_path_buf(), line: 0, message };
        let file: SplitFile = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let groups = [
            (SplitGroup::Excluded, &file.excluded),
            (SplitGroup::Train, &file.train),
            (SplitGroup::Validation, &file.validation),
            (SplitGroup::Test, &file.test),
        ];
        let mut files: Vec<(PathBuf, SplitGroup)> = Vec::new();
        for (group, patterns) in groups {
            for pattern in patterns {
                let full = data_root.join(pattern);
                let entries = glob::glob(&full.to_string_lossy())
                    .map_err(|e| parse(format!("pattern `{pattern}`: {e}")))?;
                for entry in entries {
                    let found = entry.map_err(|e| parse(format!("pattern `{pattern}`: {e}")))?;
                    let canonical = canonical(&found);
                    match files.iter().find(|(p, _)| *p == canonical).map(|(_, g)| *g) {
                        None => files.push((canonical, group)),
                        // `excluded` is read first and wins over `train`.
                        Some(SplitGroup::Excluded) if group == SplitGroup::Train => {}
                        Some(SplitGroup::Excluded) if group == SplitGroup::Excluded => {}
                        Some(other) if other == group => {}
                        Some(other) => {
                            return Err(Error::InvalidInput {
                                what: "split",
                                reason: format!(
                                    "{} is in both `{}` and `{}`",
                                    found.display(),
                                    other.name(),
                                    group.name()
                                ),
                            });
                        }
                    }
                }
            }
        }
        files.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Self { name: file.name, files })
    }

    /// The group of `file` (any path to it), `None` when the split does not name it.
    pub fn group_of(&self, file: &Path) -> Option<SplitGroup> {
        let canonical = canonical(file);
        self.files.binary_search_by(|(p, _)| p.cmp(&canonical)).ok().map(|i| self.files[i].1)
    }

    /// The files of `group`.
    pub fn files(&self, group: SplitGroup) -> impl Iterator<Item = &Path> {
        self.files.iter().filter(move |(_, g)| *g == group).map(|(p, _)| p.as_path())
    }

    /// Why `pair` may not be reported as held out under this split, or `None` when both of
    /// its clouds are in `test`.
    pub fn refusal(&self, pair: &EvalPair) -> Option<String> {
        [&pair.src, &pair.tgt].into_iter().find_map(|f| {
            let path = f.source.path();
            match self.group_of(path) {
                Some(SplitGroup::Test) => None,
                Some(g) => {
                    Some(format!("{} is in the split's `{}` group", path.display(), g.name()))
                }
                None => Some(format!("{} is not in split {}", path.display(), self.name)),
            }
        })
    }
}

/// `path` canonicalised when it exists (symbolic links, `..`), else as given.
fn canonical(path: &Path) -> PathBuf {
    path.canonicalize().unwrap_or_else(|_| path.to_path_buf())
}

/// The name `cargo xtask udge` gives a depth frame's back-projected copy, without the
/// extension: the last three components of the PNG's path without its extension, joined by
/// `-` (`rgbd/primesense/depth/00000.png` → `primesense-depth-00000`).
pub fn frame_stem(png: &Path) -> String {
    let stem = png.with_extension("");
    let parts: Vec<_> = stem.components().map(|c| c.as_os_str().to_string_lossy()).collect();
    parts[parts.len().saturating_sub(3)..].join("-")
}

/// The scans a model trained on, from its provenance's `training_data`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrainingScans {
    files: BTreeSet<PathBuf>,
    frame_stems: BTreeSet<String>,
}

impl TrainingScans {
    /// The scans of `entries`, paths relative to `base_dir` (where the training command
    /// ran; the repository root for the shipped models). Entries that name no existing file
    /// (`"500 procedural shapes"`) hold no scan; a `.ply` in a folder called `frames` is a
    /// back-projected depth frame.
    pub fn from_entries(entries: &[String], base_dir: &Path) -> Self {
        let mut scans = Self::default();
        for entry in entries {
            let path = base_dir.join(entry);
            let in_frames = path.parent().and_then(Path::file_name).is_some_and(|n| n == "frames");
            if in_frames && let Some(stem) = path.file_stem() {
                scans.frame_stems.insert(stem.to_string_lossy().into_owned());
            }
            if path.is_file() {
                scans.files.insert(canonical(&path));
            }
        }
        scans
    }

    /// Whether the model trained on no scan at all (shapes only).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty() && self.frame_stems.is_empty()
    }

    /// Whether `fragment`'s points are one of the scans.
    pub fn contains(&self, fragment: &Fragment) -> bool {
        match &fragment.source {
            CloudSource::File(path) => self.files.contains(&canonical(path)),
            CloudSource::Depth(frame) => {
                self.frame_stems.contains(&frame_stem(&frame.png))
                    || self.files.contains(&canonical(&frame.png))
            }
        }
    }

    /// Whether either cloud of `pair` is one of the scans.
    pub fn seen(&self, pair: &EvalPair) -> bool {
        self.contains(&pair.src) || self.contains(&pair.tgt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::rgbd::{DepthFrame, Intrinsics};

    fn data_dir() -> PathBuf {
        let dir = std::env::temp_dir().join(format!("msreg-splits-{}", std::process::id()));
        for f in ["a/x.ply", "a/y.ply", "b/z.ply", "m/bunny.off", "m/cow.off", "r/d/depth/0.png"] {
            let p = dir.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, "").unwrap();
        }
        dir
    }

    fn file(path: &Path) -> Fragment {
        Fragment {
            id: "f".into(),
            source: CloudSource::File(path.to_path_buf()),
            t_applied: None,
            edits: Vec::new(),
            sensor_in_file: None,
        }
    }

    fn pair(src: Fragment, tgt: Fragment) -> EvalPair {
        EvalPair {
            scene: "s".into(),
            pair_id: "p".into(),
            src,
            tgt,
            t_tgt_from_src: nalgebra::Isometry3::identity(),
            information: None,
            consecutive: false,
        }
    }

    const SPLIT: &str = r#"
        name = "t"
        train = ["a/x.ply", "m/*.off"]
        validation = ["a/y.ply"]
        test = ["b/*.ply", "r/**/*.png"]
        excluded = ["m/bunny.off"]
    "#;

    #[test]
    fn groups_follow_the_patterns_and_excluded_wins_over_train() {
        let dir = data_dir();
        let split = Split::from_toml(SPLIT, Path::new("t.toml"), &dir).unwrap();
        assert_eq!(split.group_of(&dir.join("a/x.ply")), Some(SplitGroup::Train));
        assert_eq!(split.group_of(&dir.join("a/../a/y.ply")), Some(SplitGroup::Validation));
        assert_eq!(split.group_of(&dir.join("b/z.ply")), Some(SplitGroup::Test));
        assert_eq!(split.group_of(&dir.join("m/bunny.off")), Some(SplitGroup::Excluded));
        assert_eq!(split.group_of(&dir.join("m/cow.off")), Some(SplitGroup::Train));
        assert_eq!(split.group_of(&dir.join("elsewhere.ply")), None);
        assert_eq!(split.files(SplitGroup::Train).count(), 2);

        let held_out = pair(file(&dir.join("b/z.ply")), file(&dir.join("b/z.ply")));
        assert_eq!(split.refusal(&held_out), None);
        let mixed = pair(file(&dir.join("b/z.ply")), file(&dir.join("a/y.ply")));
        assert!(split.refusal(&mixed).unwrap().contains("`validation`"));
        let outside = pair(file(&dir.join("nowhere.ply")), file(&dir.join("b/z.ply")));
        assert!(split.refusal(&outside).unwrap().contains("not in split t"));
    }

    #[test]
    fn a_file_in_two_groups_is_an_error() {
        let dir = data_dir();
        let twice = SPLIT.replace(r#"validation = ["a/y.ply"]"#, r#"validation = ["a/*.ply"]"#);
        let err = Split::from_toml(&twice, Path::new("t.toml"), &dir).unwrap_err();
        assert!(err.to_string().contains("x.ply is in both `train` and `validation`"), "{err}");
        assert!(Split::from_toml("name = 1", Path::new("t.toml"), &dir).is_err());
        assert!(Split::from_toml("name = \"t\"\ntrian = []", Path::new("t.toml"), &dir).is_err());
    }

    #[test]
    fn training_scans_match_files_and_back_projected_frames() {
        let dir = data_dir();
        let entries = vec![
            "a/x.ply".to_owned(),
            "target/udge/frames/d-depth-0.ply".to_owned(),
            "500 procedural shapes (modelnet pairs)".to_owned(),
        ];
        let scans = TrainingScans::from_entries(&entries, &dir);
        assert!(!scans.is_empty());
        assert!(scans.contains(&file(&dir.join("a/x.ply"))));
        assert!(!scans.contains(&file(&dir.join("a/y.ply"))));
        let png = dir.join("r/d/depth/0.png");
        assert_eq!(frame_stem(&png), "d-depth-0");
        let frame = Fragment {
            source: CloudSource::Depth(DepthFrame {
                png,
                intrinsics: Intrinsics::ros_default(),
                depth_units_per_m: 1000.0,
            }),
            ..file(Path::new("-"))
        };
        assert!(scans.contains(&frame));
        assert!(scans.seen(&pair(file(&dir.join("b/z.ply")), frame)));
        assert!(!scans.seen(&pair(file(&dir.join("b/z.ply")), file(&dir.join("a/y.ply")))));
        let shapes_only = TrainingScans::from_entries(&entries[2..], &dir);
        assert!(shapes_only.is_empty());
    }
}
