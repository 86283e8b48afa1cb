//! RGB-D sequences: depth images back-projected into clouds, with camera poses.
//!
//! - **Redwood-style folders** (../shared/data/rgbd): `depth/*.png` (the frame order of
//!   `rgbd.match` when present, else name order), `trajectory.log` (records `k k n` + the 4×4
//!   `T_world_from_camera` of frame `k`, read with `msreg_io::gt_log`) and optionally
//!   `intrinsics.txt` (`fx`, `fy`, `cx`, `cy`, `depth_scale` as `key value` lines; default the
//!   ROS camera, depth in millimetres).
//! - **Raw TUM RGB-D** (../shared/SPEC.md §6.4): `depth.txt` (`timestamp path`),
//!   `groundtruth.txt` (`timestamp tx ty tz qx qy qz qw`, the camera in the mocap world),
//!   each depth frame associated with the ground-truth line of the nearest timestamp (within
//!   [`TUM_MAX_TIME_DIFFERENCE_S`], TUM's `associate.py` default), depth ÷ 5000, per-camera
//!   intrinsics chosen by the `freiburg1/2/3` in the folder name.
//!
//! Frame `k + gap` is the source and frame `k` the target:
//! `t_tgt_from_src = T_world_from_k⁻¹ · T_world_from_(k+gap)`. A folder with depth images but
//! no poses is reported as unusable.

use std::path::{Path, PathBuf};

use msreg_geometry::PointCloud;
use msreg_io::gt_log::read_gt_log;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use super::{
    CloudSource, EvalPair, Fragment, LoadOptions, PairList, file_name, read_text, sorted_dirs,
    sorted_files,
};
use crate::error::{Error, Result};

/// Largest time difference between a depth frame and its ground-truth pose, seconds.
pub const TUM_MAX_TIME_DIFFERENCE_S: f64 = 0.02;

/// TUM's depth scale: a pixel value of 5000 is 1 m.
pub const TUM_DEPTH_UNITS_PER_M: f64 = 5000.0;

/// Pinhole intrinsics, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point, x.
    pub cx: f64,
    /// Principal point, y.
    pub cy: f64,
}

impl Intrinsics {
    /// ROS's default Kinect calibration (TUM's `ROS default`, Open3D's PrimeSense default).
    pub fn ros_default() -> Self {
        Self { fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5 }
    }

    /// The calibration of TUM's freiburg camera `camera` (1, 2 or 3); the ROS default
    /// otherwise.
    pub fn tum_freiburg(camera: u8) -> Self {
        match camera {
            1 => Self { fx: 517.3, fy: 516.5, cx: 318.6, cy: 255.3 },
            2 => Self { fx: 520.9, fy: 521.0, cx: 325.1, cy: 249.7 },
            3 => Self { fx: 535.4, fy: 539.2, cx: 320.1, cy: 247.6 },
            _ => Self::ros_default(),
        }
    }
}

/// One depth image and how to back-project it.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// The 16-bit PNG.
    pub png: PathBuf,
    /// The camera.
    pub intrinsics: Intrinsics,
    /// Pixel value of one metre (5000 for TUM, 1000 for millimetre depth).
    pub depth_units_per_m: f64,
}

impl DepthFrame {
    /// The points of the valid (non-zero) pixels, in the camera frame:
    /// `Z = value / depth_units_per_m`, `X = (u − cx) Z / fx`, `Y = (v − cy) Z / fy`.
    ///
    /// # Errors
    /// [`Error::Dataset`] if the PNG cannot be decoded, is not 16-bit grey, or has no valid
    /// pixel.
    pub fn back_project(&self) -> Result<PointCloud> {
        let dataset_error = |message: String| Error::Dataset { path: self.png.clone(), message };
        let image = image::open(&self.png).map_err(|e| dataset_error(e.to_string()))?;
        let image::DynamicImage::ImageLuma16(depth) = image else {
            return Err(dataset_error(format!(
                "depth image is {:?}, expected 16-bit grey",
                image.color()
            )));
        };
        let Intrinsics { fx, fy, cx, cy } = self.intrinsics;
        let mut points = Vec::new();
        for (u, v, pixel) in depth.enumerate_pixels() {
            let raw = pixel.0[0];
            if raw == 0 {
                continue;
            }
            let z = f64::from(raw) / self.depth_units_per_m;
            let x = (f64::from(u) - cx) * z / fx;
            let y = (f64::from(v) - cy) * z / fy;
            points.push(Point3::new(x as f32, y as f32, z as f32));
        }
        if points.is_empty() {
            return Err(dataset_error("no valid depth pixel".into()));
        }
        Ok(PointCloud::new(points))
    }
}

/// Pairs `(k + gap → k)` of a pose-annotated frame sequence.
fn frame_pairs(
    scene: &str,
    frames: &[(String, DepthFrame, Isometry3<f64>)],
    options: &LoadOptions,
) -> Vec<EvalPair> {
    let mut pairs = Vec::new();
    let mut k = 0;
    while k + options.frame_gap < frames.len() {
        let (tgt_id, tgt_frame, t_world_from_tgt) = &frames[k];
        let (src_id, src_frame, t_world_from_src) = &frames[k + options.frame_gap];
        pairs.push(EvalPair {
            scene: scene.to_owned(),
            pair_id: format!("{tgt_id}_{src_id}"),
            src: Fragment {
                id: src_id.clone(),
                source: CloudSource::Depth(src_frame.clone()),
                t_applied: None,
                edits: Vec::new(),
                sensor_in_file: Some(Point3::origin()),
            },
            tgt: Fragment {
                id: tgt_id.clone(),
                source: CloudSource::Depth(tgt_frame.clone()),
                t_applied: None,
                edits: Vec::new(),
                sensor_in_file: Some(Point3::origin()),
            },
            t_tgt_from_src: t_world_from_tgt.inverse() * t_world_from_src,
            information: None,
            consecutive: options.frame_gap <= 1,
        });
        k += options.frame_stride;
    }
    pairs
}

/// Redwood-style folders: `root` itself, or each of its sub-folders, with `depth/` images.
///
/// # Errors
/// A malformed `trajectory.log` or `intrinsics.txt`, or a folder that cannot be listed.
pub fn load_redwood(root: &Path, options: &LoadOptions) -> Result<PairList> {
    let mut list = PairList::default();
    let candidates =
        if root.join("depth").is_dir() { vec![root.to_path_buf()] } else { sorted_dirs(root)? };
    for dir in candidates {
        let scene = file_name(&dir);
        let depth = depth_images(&dir)?;
        if depth.is_empty() {
            // A loose depth frame (e.g. `TUM_depth.png`) without a sequence around it.
            let loose = sorted_files(&dir)?.into_iter().any(|p| {
                let name = file_name(&p).to_ascii_lowercase();
                name.contains("depth") && name.ends_with(".png")
            });
            if loose {
                list.skip(
                    &scene,
                    "sequence",
                    "a depth image but no trajectory.log: no usable poses",
                );
            }
            continue;
        }
        let trajectory = dir.join("trajectory.log");
        if !trajectory.is_file() {
            list.skip(&scene, "sequence", "depth images but no trajectory.log: no usable poses");
            continue;
        }
        let (intrinsics, depth_units_per_m) = read_intrinsics(&dir.join("intrinsics.txt"))?;
        let poses = read_gt_log(&trajectory)?;
        let mut frames = Vec::new();
        for pose in poses {
            let Some(png) = depth.get(pose.i) else {
                list.skip(&scene, format!("frame {}", pose.i), "no depth image for this pose");
                continue;
            };
            let frame = DepthFrame { png: png.clone(), intrinsics, depth_units_per_m };
            frames.push((pose.i.to_string(), frame, pose.t_i_from_j));
        }
        list.pairs.extend(frame_pairs(&scene, &frames, options));
    }
    Ok(list)
}

/// The depth images of a Redwood-style folder, in frame order.
fn depth_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let matches = dir.join("rgbd.match");
    if matches.is_file() {
        return Ok(read_text(&matches)?
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(|rel| dir.join(rel))
            .collect());
    }
    Ok(sorted_files(&dir.join("depth"))?
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect())
}

/// A Redwood-style `intrinsics.txt` (`key value` lines: `fx`, `fy`, `cx`, `cy`,
/// `depth_scale`): the camera and the depth units per metre; the ROS default and millimetres
/// for keys (or a file) that are absent.
///
/// # Errors
/// [`Error::Io`] if the file exists but cannot be read, [`Error::Parse`] for a non-numeric
/// value.
pub fn read_intrinsics(path: &Path) -> Result<(Intrinsics, f64)> {
    let mut k = Intrinsics::ros_default();
    let mut scale = 1000.0;
    if !path.is_file() {
        return Ok((k, scale));
    }
    for (n, line) in read_text(path)?.lines().enumerate() {
        let mut words = line.split_whitespace();
        let (Some(key), Some(value)) = (words.next(), words.next()) else { continue };
        let value: f64 = value.parse().map_err(|_| Error::Parse {
            path: path.to_path_buf(),
            line: n + 1,
            message: format!("`{key}` has a non-numeric value"),
        })?;
        match key {
            "fx" => k.fx = value,
            "fy" => k.fy = value,
            "cx" => k.cx = value,
            "cy" => k.cy = value,
            "depth_scale" => scale = value,
            _ => {}
        }
    }
    Ok((k, scale))
}

/// Raw TUM RGB-D sequences: `root` itself, or each of its sub-folders, with a `depth.txt`.
///
/// # Errors
/// A malformed `depth.txt` or `groundtruth.txt`.
pub fn load_tum_raw(root: &Path, options: &LoadOptions) -> Result<PairList> {
    let mut list = PairList::default();
    let candidates = if root.join("depth.txt").is_file() {
        vec![root.to_path_buf()]
    } else {
        sorted_dirs(root)?
    };
    for dir in candidates.into_iter().filter(|d| d.join("depth.txt").is_file()) {
        let scene = file_name(&dir);
        let gt_path = dir.join("groundtruth.txt");
        if !gt_path.is_file() {
            list.skip(&scene, "sequence", "no groundtruth.txt: no usable poses");
            continue;
        }
        let gt = parse_tum_groundtruth(&read_text(&gt_path)?, &gt_path)?;
        let depth_path = dir.join("depth.txt");
        let depth = parse_tum_list(&read_text(&depth_path)?, &depth_path)?;
        let intrinsics = Intrinsics::tum_freiburg(freiburg_camera(&scene));
        let mut frames = Vec::new();
        for (stamp, rel) in depth {
            let Some(pose) = nearest_pose(&gt, stamp) else {
                list.skip(&scene, format!("frame {rel}"), "no ground-truth pose within 0.02 s");
                continue;
            };
            let png = dir.join(&rel);
            if !png.is_file() {
                list.skip(&scene, format!("frame {rel}"), "depth image missing");
                continue;
            }
            let frame = DepthFrame { png, intrinsics, depth_units_per_m: TUM_DEPTH_UNITS_PER_M };
            frames.push((format!("{stamp:.6}"), frame, pose));
        }
        list.pairs.extend(frame_pairs(&scene, &frames, options));
    }
    Ok(list)
}

/// The freiburg camera named in a TUM sequence name (`rgbd_dataset_freiburg2_…`), 0 if none.
fn freiburg_camera(scene: &str) -> u8 {
    ["freiburg1", "freiburg2", "freiburg3"]
        .iter()
        .zip(1..)
        .find(|(tag, _)| scene.contains(*tag))
        .map_or(0, |(_, camera)| camera)
}

/// `timestamp value…` lines of a TUM list (`#` comments); returns the timestamp and the first
/// value.
fn parse_tum_list(text: &str, path: &Path) -> Result<Vec<(f64, String)>> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut words = line.split_whitespace();
        let stamp = words.next().and_then(|w| w.parse::<f64>().ok());
        let (Some(stamp), Some(value)) = (stamp, words.next()) else {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                line: n + 1,
                message: "expected `timestamp filename`".into(),
            });
        };
        rows.push((stamp, value.to_owned()));
    }
    Ok(rows)
}

/// TUM's `groundtruth.txt`: `timestamp tx ty tz qx qy qz qw`, the camera's pose in the
/// world, sorted by timestamp.
///
/// # Errors
/// [`Error::Parse`] for a line without 8 numbers or a zero quaternion.
pub fn parse_tum_groundtruth(text: &str, path: &Path) -> Result<Vec<(f64, Isometry3<f64>)>> {
    let mut poses = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parse_error = |message: &str| Error::Parse {
            path: path.to_path_buf(),
            line: n + 1,
            message: message.to_owned(),
        };
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| parse_error("non-numeric entry"))?;
        let [stamp, tx, ty, tz, qx, qy, qz, qw] = v[..] else {
            return Err(parse_error("expected `timestamp tx ty tz qx qy qz qw`"));
        };
        let q = Quaternion::new(qw, qx, qy, qz);
        if !q.norm().is_finite() || q.norm() <= 1e-9 {
            return Err(parse_error("zero quaternion"));
        }
        let pose = Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(q),
        );
        poses.push((stamp, pose));
    }
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(poses)
}

/// The pose of the nearest timestamp to `stamp`, if within [`TUM_MAX_TIME_DIFFERENCE_S`].
fn nearest_pose(gt: &[(f64, Isometry3<f64>)], stamp: f64) -> Option<Isometry3<f64>> {
    let at = gt.partition_point(|(t, _)| *t < stamp);
    [at.checked_sub(1), Some(at)]
        .into_iter()
        .flatten()
        .filter_map(|i| gt.get(i))
        .min_by(|a, b| (a.0 - stamp).abs().total_cmp(&(b.0 - stamp).abs()))
        .filter(|(t, _)| (t - stamp).abs() <= TUM_MAX_TIME_DIFFERENCE_S)
        .map(|(_, pose)| *pose)
}
