//! Binary PLY writer, atomic on the file system.

use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use msreg_geometry::PointCloud;

use crate::error::{Error, Result};

/// Writes `cloud` as binary little-endian PLY: `float x y z`, then `float nx ny nz` if the
/// cloud has normals, then `uchar red green blue` if it has colours.
///
/// The file is written to a temporary file in the same directory, flushed to disk, and
/// renamed over `path`, so a reader never sees a half-written file and a failed write leaves
/// any previous file intact. A cloud without points writes a valid file with no vertex
/// (which [`crate::read_cloud`] then rejects as empty).
///
/// # Errors
/// [`Error::Io`] if the temporary file cannot be created, written or renamed.
pub fn write_ply(path: &Path, cloud: &PointCloud) -> Result<()> {
    write_atomic(path, &encode(cloud))
}

fn encode(cloud: &PointCloud) -> Vec<u8> {
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by msreg\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n",
        cloud.len()
    );
    let normals = cloud.normals();
    let colors = cloud.colors();
    if normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    header.push_str("end_header\n");
    let row_bytes =
        12 + if normals.is_some() { 12 } else { 0 } + if colors.is_some() { 3 } else { 0 };
    let mut out = Vec::with_capacity(header.len() + row_bytes * cloud.len());
    out.extend_from_slice(header.as_bytes());
    for (i, p) in cloud.positions().iter().enumerate() {
        for v in p.iter() {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(n) = normals.and_then(|n| n.get(i)) {
            for v in n.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        if let Some(c) = colors.and_then(|c| c.get(i)) {
            out.extend_from_slice(c);
        }
    }
    out
}

/// Writes `bytes` to `path` through a temporary sibling and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    // Unique per process and call, so concurrent writers never share a temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let io = |p: &Path, source| Error::Io { path: p.to_path_buf(), source };
    let file_name = path
        .file_name()
        .ok_or_else(|| {
            io(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "the path names no file"),
            )
        })?
        .to_string_lossy();
    let tmp = path.with_file_name(format!(
        ".{file_name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .map_err(|e| io(&tmp, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io(path, e)));
    if result.is_err() {
        // Best effort: the temporary file may not exist, and the first error is the one to
        // report.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;
    use crate::{read_cloud, read_cloud_with_report};

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("msreg-io-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trips_positions_normals_and_colours_exactly() {
        let d = dir("roundtrip");
        let positions =
            vec![Point3::new(0.1f32, -2.5, 3.0e7), Point3::new(f32::MIN_POSITIVE, 1.0 / 3.0, -0.0)];
        let cloud = PointCloud::new(positions.clone())
            .with_normals(vec![Vector3::x(), Vector3::new(0.6, 0.8, 0.0)])
            .unwrap()
            .with_colors(vec![[1, 2, 3], [255, 0, 128]])
            .unwrap();
        for c in [
            cloud.clone(),
            PointCloud::new(positions.clone()),
            PointCloud::new(positions).with_colors(vec![[9; 3]; 2]).unwrap(),
        ] {
            let path = d.join("c.ply");
            write_ply(&path, &c).unwrap();
            let (back, report) = read_cloud_with_report(&path).unwrap();
            assert_eq!(back, c);
            assert_eq!(report.dropped_non_finite, 0);
        }
        // No temporary file is left behind.
        let names: Vec<_> =
            std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("c.ply")]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn write_errors_name_the_path_and_empty_clouds_read_back_as_errors() {
        let err =
            write_ply(Path::new("/nonexistent-dir/x.ply"), &PointCloud::default()).unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
        let d = dir("empty");
        let path = d.join("e.ply");
        write_ply(&path, &PointCloud::default()).unwrap();
        assert!(read_cloud(&path).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
