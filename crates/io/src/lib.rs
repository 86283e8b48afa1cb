//! # msreg-io
//!
//! File formats of point clouds, meshes and poses: the adapters that read and write files,
//! outside the domain crate (`msreg-geometry`, whose types they produce).
//!
//! Point-cloud, mesh and pose files: reading (PLY, PCD, XYZ/TXT/CSV, legacy VTK, OFF, OBJ,
//! each optionally gzip-compressed), writing binary PLY, sampling mesh surfaces, and the
//! 3DMatch `gt.log` ([`gt_log`]: training-pair sources and benchmarks both need it).
//!
//! Every reader takes untrusted bytes: bad input gives an [`Error`] naming the file and what
//! is wrong (with a line number or byte offset where one is known), never a panic, and no
//! allocation is sized by a header count alone ([`limits`]).
//!
//! ```
//! use msreg_io::{Format, parse_cloud};
//!
//! let text = b"x y z\n0 0 0\n1 2 3\nnan 0 0\n";
//! let (cloud, report) = parse_cloud(text, Format::Xyz, "inline.xyz")?;
//! assert_eq!(cloud.len(), 2);
//! assert_eq!(report.dropped_non_finite, 1);
//! # Ok::<(), msreg_io::Error>(())
//! ```

pub mod error;
pub mod gt_log;
mod gzip;
pub mod limits;
mod mesh;
mod obj;
mod off;
mod pcd;
mod ply;
mod ply_write;
mod points;
mod pose;
mod sample;
mod scan;
mod text;
mod vtk;

use std::path::{Path, PathBuf};

pub use error::{Error, Result};
pub use mesh::TriangleMesh;
pub use ply_write::write_ply;
pub use pose::{
    format_named_poses, parse_named_poses, parse_pose_list_csv, parse_transform, read_named_poses,
    read_pose_list_csv, read_transform, write_named_poses,
};
pub use sample::sample_surface;

use msreg_geometry::PointCloud;

/// A file format, chosen from the file name ([`Format::from_path`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Stanford PLY: ascii, binary little- or big-endian; may carry faces.
    Ply,
    /// PCL's PCD: ascii, binary or binary_compressed (LZF).
    Pcd,
    /// Delimited text, one point per line: `.xyz`, `.txt`, `.csv`, `.pts`.
    Xyz,
    /// Legacy VTK, ASCII `POLYDATA` (or `UNSTRUCTURED_GRID`) points.
    Vtk,
    /// Object File Format (`OFF`, `COFF`, `NOFF`); carries faces.
    Off,
    /// Wavefront OBJ; carries faces.
    Obj,
}

impl Format {
    /// The format named by the extension of `path` (case-insensitive, a trailing `.gz`
    /// looked through), or `None` for an extension no reader handles.
    pub fn from_path(path: &Path) -> Option<Self> {
        let inner = if is_gzip_path(path) { Path::new(path.file_stem()?) } else { path };
        let ext = inner.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => Self::Ply,
            "pcd" => Self::Pcd,
            "xyz" | "txt" | "csv" | "pts" => Self::Xyz,
            "vtk" => Self::Vtk,
            "off" => Self::Off,
            "obj" => Self::Obj,
            _ => return None,
        })
    }

    /// Whether files of this format can carry faces ([`read_mesh`] reads them).
    pub fn carries_faces(self) -> bool {
        matches!(self, Self::Ply | Self::Off | Self::Obj)
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Ply => "PLY",
            Self::Pcd => "PCD",
            Self::Xyz => "XYZ",
            Self::Vtk => "VTK",
            Self::Off => "OFF",
            Self::Obj => "OBJ",
        })
    }
}

/// What a reader did besides returning the points.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub struct LoadReport {
    /// The format the file was parsed as.
    pub format: Format,
    /// Points decoded from the file, before dropping.
    pub points_read: usize,
    /// Points dropped because a coordinate was NaN or infinite (PCD marks invalid pixels of
    /// organised clouds this way).
    pub dropped_non_finite: usize,
    /// Whether the file was gzip-compressed.
    pub gzip: bool,
}

/// Reads a point cloud, choosing the format from the extension ([`Format::from_path`]).
///
/// For a mesh file (OFF, OBJ, PLY with faces) the cloud is the mesh vertices, with their
/// normals and colours where the file has them. Points with a non-finite coordinate are
/// dropped and a `tracing` warning says how many; [`read_cloud_with_report`] returns the
/// count instead.
///
/// # Errors
/// [`Error::Io`] if the file cannot be read, [`Error::Unsupported`] for an unknown extension
/// or an unsupported variant of a format (binary VTK), [`Error::TooLarge`] past
/// [`limits::MAX_FILE_BYTES`] or [`limits::MAX_DECOMPRESSED_BYTES`], and [`Error::Parse`]
/// for malformed content or a file left with no finite point.
pub fn read_cloud(path: &Path) -> Result<PointCloud> {
    let (cloud, report) = read_cloud_with_report(path)?;
    if report.dropped_non_finite > 0 {
        tracing::warn!(
            path = %path.display(),
            dropped = report.dropped_non_finite,
            kept = cloud.len(),
            "dropped points with non-finite coordinates"
        );
    }
    Ok(cloud)
}

/// [`read_cloud`], also returning what the reader dropped, and logging nothing.
///
/// # Errors
/// As [`read_cloud`].
pub fn read_cloud_with_report(path: &Path) -> Result<(PointCloud, LoadReport)> {
    let (format, bytes, gzip) = load(path)?;
    let (cloud, mut report) = parse_cloud(&bytes, format, &path.display().to_string())?;
    report.gzip = gzip;
    Ok((cloud, report))
}

/// Parses an uncompressed file held in memory; `name` is used in error messages only.
///
/// The in-memory twin of [`read_cloud_with_report`], and the entry point of the fuzz
/// targets.
///
/// # Errors
/// [`Error::Parse`] for malformed content or no finite point, [`Error::Unsupported`] for an
/// unsupported variant of a format, [`Error::TooLarge`] for a PCD `binary_compressed` body
/// that would decompress past [`limits::MAX_DECOMPRESSED_BYTES`].
pub fn parse_cloud(bytes: &[u8], format: Format, name: &str) -> Result<(PointCloud, LoadReport)> {
    let raw = match format {
        Format::Ply => ply::parse(bytes, name)?.points,
        Format::Pcd => pcd::parse(bytes, name)?,
        Format::Xyz => text::parse(bytes, name)?,
        Format::Vtk => vtk::parse(bytes, name)?,
        Format::Off => off::parse(bytes, name)?.points,
        Format::Obj => obj::parse(bytes, name)?.points,
    };
    raw.finish(name, format)
}

/// Reads a triangle mesh: OFF (and `COFF`/`NOFF`), OBJ, or PLY with a `face` element, each
/// optionally gzip-compressed. Polygons are fan-triangulated.
///
/// # Errors
/// As [`read_cloud`], plus [`Error::Unsupported`] for a format without faces and
/// [`Error::Parse`] for a file with no face, a face index out of range, or a non-finite
/// vertex (which cannot be dropped without renumbering the faces).
pub fn read_mesh(path: &Path) -> Result<TriangleMesh> {
    let (format, bytes, _) = load(path)?;
    parse_mesh(&bytes, format, &path.display().to_string())
}

/// Parses an uncompressed mesh file held in memory; `name` is used in error messages only.
///
/// # Errors
/// As [`read_mesh`].
pub fn parse_mesh(bytes: &[u8], format: Format, name: &str) -> Result<TriangleMesh> {
    let raw = match format {
        Format::Ply => ply::parse(bytes, name)?,
        Format::Off => off::parse(bytes, name)?,
        Format::Obj => obj::parse(bytes, name)?,
        Format::Pcd | Format::Vtk | Format::Xyz => {
            return Err(unsupported(name, format!("{format} files carry no faces")));
        }
    };
    TriangleMesh::from_raw(raw, name)
}

/// Reads `path` into memory, decompressing a `.gz` file; returns the format of the content.
fn load(path: &Path) -> Result<(Format, Vec<u8>, bool)> {
    let format = Format::from_path(path).ok_or_else(|| Error::Unsupported {
        path: path.to_path_buf(),
        message: "unknown extension (expected .ply, .pcd, .xyz, .txt, .csv, .pts, .vtk, .off \
                  or .obj, optionally followed by .gz)"
            .to_owned(),
    })?;
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > limits::MAX_FILE_BYTES {
        return Err(Error::TooLarge {
            path: path.to_path_buf(),
            what: "the file",
            size,
            limit: limits::MAX_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    if is_gzip_path(path) {
        let name = path.display().to_string();
        Ok((format, gzip::decompress(&bytes, &name)?, true))
    } else {
        Ok((format, bytes, false))
    }
}

fn is_gzip_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// A [`Error::Parse`] for the file `name`.
pub(crate) fn parse_error(name: &str, message: impl Into<String>) -> Error {
    Error::Parse { path: PathBuf::from(name), message: message.into() }
}

/// An [`Error::Unsupported`] for the file `name`.
pub(crate) fn unsupported(name: &str, message: impl Into<String>) -> Error {
    Error::Unsupported { path: PathBuf::from(name), message: message.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_from_extension_sees_through_gz() {
        let f = |p: &str| Format::from_path(Path::new(p));
        assert_eq!(f("a/b.PLY"), Some(Format::Ply));
        assert_eq!(f("b.ply.gz"), Some(Format::Ply));
        assert_eq!(f("c.csv"), Some(Format::Xyz));
        assert_eq!(f("d.OFF.GZ"), Some(Format::Off));
        assert_eq!(f("e.gz"), None);
        assert_eq!(f("f.las"), None);
        assert_eq!(f("noext"), None);
    }

    #[test]
    fn unknown_extension_and_missing_file_are_errors() {
        let err = read_cloud(Path::new("/nonexistent/x.las")).unwrap_err();
        assert!(matches!(err, Error::Unsupported { .. }), "{err}");
        let err = read_cloud(Path::new("/nonexistent/x.ply")).unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
        assert!(err.to_string().contains("/nonexistent/x.ply"));
    }

    #[test]
    fn empty_input_is_an_error_in_every_format() {
        for format in [Format::Ply, Format::Pcd, Format::Xyz, Format::Vtk, Format::Off, Format::Obj]
        {
            let err = parse_cloud(b"", format, "empty").unwrap_err();
            assert!(matches!(err, Error::Parse { .. }), "{format}: {err}");
            assert!(err.to_string().starts_with("empty:"), "{format}: {err}");
        }
    }

    #[test]
    fn mesh_of_a_faceless_format_is_unsupported() {
        let err = parse_mesh(b"0 0 0\n", Format::Xyz, "m").unwrap_err();
        assert!(matches!(err, Error::Unsupported { .. }), "{err}");
    }

    #[test]
    fn gzip_files_round_trip_and_corrupt_ones_fail() {
        use std::io::Write as _;
        let dir = std::env::temp_dir().join(format!("msreg-io-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.xyz.gz");
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(b"1 2 3\n4 5 6\n").unwrap();
        let mut gz = enc.finish().unwrap();
        std::fs::write(&path, &gz).unwrap();
        let (cloud, report) = read_cloud_with_report(&path).unwrap();
        assert_eq!(cloud.len(), 2);
        assert!(report.gzip);
        // Flip a byte of the deflate stream: the CRC or the stream itself must catch it.
        let mid = gz.len() / 2;
        gz[mid] ^= 0x55;
        std::fs::write(&path, &gz).unwrap();
        let err = read_cloud(&path).unwrap_err();
        assert!(matches!(err, Error::Parse { .. }), "{err}");
        assert!(err.to_string().contains("gzip"), "{err}");
        std::fs::write(&path, b"not gzip at all").unwrap();
        assert!(read_cloud(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
