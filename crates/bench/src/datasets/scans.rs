//! Range scans with world poses: a folder of scans and one pose file per sequence.
//!
//! Pose files recognised in the folder (or in each sub-folder):
//!
//! - `poses_world_from_scan.txt`: a name line then the 4×4 `T_world_from_scan`, repeated
//!   (`msreg_io::read_named_poses`);
//! - a Stanford `*.conf`: `bmesh <file> tx ty tz qx qy qz qw` lines ([`parse_conf`]);
//! - libpointmatcher's `*List.csv` with `gT00 … gT33` columns
//!   (`msreg_io::read_pose_list_csv`); a list without those columns has no usable
//!   pose and is reported.
//!
//! A scan's sensor is known to be at its file frame's origin only where the folder holds a
//! [`SENSORS_FILE`] that says `origin` (as `simulate-scans` and `simulate-rooms` write):
//! pose files do not say, and a Stanford scan's frame is not its scanner's.
//!
//! Scans are paired in the pose file's order: scan `k + gap` (source) onto scan `k`
//! (target), `t_tgt_from_src = T_world_from_k⁻¹ · T_world_from_(k+gap)`.

use std::path::{Path, PathBuf};

use msreg_io::{read_named_poses, read_pose_list_csv};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use super::{
    CloudSource, EvalPair, Fragment, LoadOptions, PairList, file_name, read_text, sorted_dirs,
    sorted_files,
};
use crate::error::{Error, Result};

/// The file of a scan folder that says where its scans' sensors were: `origin` (each scan
/// in its sensor's frame).
pub const SENSORS_FILE: &str = "sensors.txt";

/// The sensor position of the scans of `dir`, in each file's frame, when its
/// [`SENSORS_FILE`] says `origin`; `None` otherwise.
fn sensor_in_files(dir: &Path) -> Option<Point3<f64>> {
    let text = std::fs::read_to_string(dir.join(SENSORS_FILE)).ok()?;
    (text.trim() == "origin").then(Point3::origin)
}

/// Parses a Stanford `.conf`: each `bmesh <file> tx ty tz qx qy qz qw` line gives the scan's
/// `T_world_from_scan = [R(q)ᵀ | t]`. The file stores the rotation's conjugate: with the
/// transpose, the bunny's `bun.conf` reproduces the `poses_world_from_scan.txt` derived from
/// it. `camera` and other lines are ignored.
///
/// # Errors
/// [`Error::Parse`] for a `bmesh` line without a file and 7 numbers, or a zero quaternion.
pub fn parse_conf(text: &str, path: &Path) -> Result<Vec<(String, Isometry3<f64>)>> {
    let mut poses = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("bmesh") {
            continue;
        }
        let parse_error = |message: &str| Error::Parse {
            path: path.to_path_buf(),
            line: n + 1,
            message: message.to_owned(),
        };
        let file = words.next().ok_or_else(|| parse_error("bmesh line without a file"))?;
        let v: Vec<f64> = words
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| parse_error("non-numeric pose entry"))?;
        let [tx, ty, tz, qx, qy, qz, qw] = v[..] else {
            return Err(parse_error("expected `bmesh file tx ty tz qx qy qz qw`"));
        };
        let q = Quaternion::new(qw, qx, qy, qz);
        if !q.norm().is_finite() || q.norm() <= 1e-9 {
            return Err(parse_error("zero quaternion"));
        }
        let rotation = UnitQuaternion::from_quaternion(q).inverse();
        poses.push((
            file.to_owned(),
            Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation),
        ));
    }
    Ok(poses)
}

/// Scan names with their `T_world_from_scan`, in file order.
type NamedPoses = Vec<(String, Isometry3<f64>)>;

/// The pose files of one folder, each with its poses; lists without poses are reported in
/// `list`.
fn pose_files(dir: &Path, list: &mut PairList) -> Result<Vec<(PathBuf, NamedPoses)>> {
    let scene = file_name(dir);
    let mut found = Vec::new();
    for path in sorted_files(dir)? {
        let name = file_name(&path);
        let ext =
            path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
        if name == "poses_world_from_scan.txt" {
            found.push((path.clone(), read_named_poses(&path)?));
        } else if ext == "conf" {
            let poses = parse_conf(&read_text(&path)?, &path)?;
            found.push((path.clone(), poses));
        } else if ext == "csv" {
            let text = read_text(&path)?;
            let header = text.lines().next().unwrap_or_default();
            if !header.trim_start().starts_with("reading") {
                continue;
            }
            if header.contains("gT00") {
                found.push((path.clone(), read_pose_list_csv(&path)?));
            } else {
                list.skip(&scene, name, "a scan list without poses (no gT00..gT33 columns)");
            }
        }
    }
    Ok(found)
}

/// The scan pairs of `root` and of each of its sub-folders.
///
/// # Errors
/// A malformed pose file, or a folder that cannot be listed.
pub fn load(root: &Path, options: &LoadOptions) -> Result<PairList> {
    let mut list = PairList::default();
    let mut dirs = vec![root.to_path_buf()];
    dirs.extend(sorted_dirs(root)?);
    for dir in dirs {
        let files = pose_files(&dir, &mut list)?;
        let sensor_in_file = sensor_in_files(&dir);
        let several = files.len() > 1;
        for (pose_file, poses) in files {
            let scene = if several {
                format!("{}/{}", file_name(&dir), file_name(&pose_file))
            } else {
                file_name(&dir)
            };
            let mut scans = Vec::new();
            for (name, pose) in poses {
                let path = dir.join(&name);
                if path.is_file() {
                    scans.push((name, path, pose));
                } else {
                    list.skip(&scene, name, format!("{} missing", path.display()));
                }
            }
            let mut k = 0;
            while k + options.frame_gap < scans.len() {
                let (tgt_name, tgt_path, t_world_from_tgt) = &scans[k];
                let (src_name, src_path, t_world_from_src) = &scans[k + options.frame_gap];
                let fragment = |name: &str, path: &Path| Fragment {
                    id: name.to_owned(),
                    source: CloudSource::File(path.to_path_buf()),
                    t_applied: None,
                    edits: Vec::new(),
                    sensor_in_file,
                };
                list.pairs.push(EvalPair {
                    scene: scene.clone(),
                    pair_id: format!("{tgt_name}_{src_name}"),
                    src: fragment(src_name, src_path),
                    tgt: fragment(tgt_name, tgt_path),
                    t_tgt_from_src: t_world_from_tgt.inverse() * t_world_from_src,
                    information: None,
                    consecutive: options.frame_gap <= 1,
                });
                k += options.frame_stride;
            }
        }
    }
    Ok(list)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensors_are_at_the_origin_only_where_the_folder_says() {
        let dir = std::env::temp_dir().join(format!("msreg-sensors-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let _ = std::fs::remove_file(dir.join(SENSORS_FILE));
        assert_eq!(sensor_in_files(&dir), None, "no file: unknown");
        std::fs::write(dir.join(SENSORS_FILE), "origin\n").unwrap();
        assert_eq!(sensor_in_files(&dir), Some(Point3::origin()));
        std::fs::write(dir.join(SENSORS_FILE), "somewhere\n").unwrap();
        assert_eq!(sensor_in_files(&dir), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
