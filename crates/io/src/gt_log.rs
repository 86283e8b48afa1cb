//! The 3DMatch / Redwood trajectory format (`gt.log`): repeated 5-line records `i j n` and a
//! 4×4 matrix that maps points of fragment `j` into fragment `i`'s frame
//! (../shared/SPEC.md §6.1).

use std::path::{Path, PathBuf};

use msreg_geometry::transform::isometry_from_matrix;
use nalgebra::{Isometry3, Matrix4};

use crate::error::{Error, Result};

/// One record of a `gt.log`.
#[derive(Debug, Clone, PartialEq)]
pub struct GtPair {
    /// The fragment whose frame the matrix maps into.
    pub i: usize,
    /// The fragment the matrix maps from.
    pub j: usize,
    /// The number of fragments of the scene, as the file states it.
    pub n_fragments: usize,
    /// `p_i = T p_j`.
    pub t_i_from_j: Isometry3<f64>,
}

/// Reads a `gt.log` file.
///
/// # Errors
/// [`Error::Io`] if it cannot be read, [`Error::Parse`] for a malformed record (with its line).
pub fn read_gt_log(path: &Path) -> Result<Vec<GtPair>> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    parse_gt_log(&text, &path.to_string_lossy())
}

/// Parses the text of a `gt.log`; `name` is used in error messages.
///
/// # Errors
/// [`Error::Parse`] for a header without three integers, a matrix row without four numbers,
/// a truncated record, or a matrix that is not a rigid transform.
pub fn parse_gt_log(text: &str, name: &str) -> Result<Vec<GtPair>> {
    let parse_error = |line: usize, message: String| Error::Parse {
        path: PathBuf::from(name),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let mut pairs = Vec::new();
    while let Some((line_no, header)) = lines.next() {
        let ids: Vec<usize> = header
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| parse_error(line_no + 1, format!("record header `{header}`: {e}")))?;
        let [i, j, n_fragments] = ids[..] else {
            return Err(parse_error(
                line_no + 1,
                format!("record header `{header}` must be `i j n`"),
            ));
        };
        let mut m = Matrix4::zeros();
        for r in 0..4 {
            let (row_no, row) = lines.next().ok_or_else(|| {
                parse_error(line_no + 1, "record truncated: expected 4 matrix rows".into())
            })?;
            let values: Vec<f64> = row
                .split_whitespace()
                .map(str::parse)
                .collect::<std::result::Result<_, _>>()
                .map_err(|e| parse_error(row_no + 1, format!("matrix row `{row}`: {e}")))?;
            if values.len() != 4 {
                return Err(parse_error(
                    row_no + 1,
                    format!("matrix row has {} values, expected 4", values.len()),
                ));
            }
            for (c, v) in values.into_iter().enumerate() {
                m[(r, c)] = v;
            }
        }
        let t_i_from_j = isometry_from_matrix(&m)
            .map_err(|e| parse_error(line_no + 1, format!("record {i} {j}: {e}")))?;
        pairs.push(GtPair { i, j, n_fragments, t_i_from_j });
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_records_with_tabs_and_rejects_bad_ones() {
        let text = "0\t 1\t 60\t\n 1 0 0 0\n0 1 0 0\n0 0 1 2\n0 0 0 1\n\n3 7 60\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
        let pairs = parse_gt_log(text, "t").unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!((pairs[1].i, pairs[1].j, pairs[1].n_fragments), (3, 7, 60));
        assert_eq!(pairs[0].t_i_from_j.translation.vector.z, 2.0);
        assert!(parse_gt_log("0 1 60\n1 0 0 0\n0 1 0 0\n", "t").is_err());
        assert!(parse_gt_log("0 1\n", "t").is_err());
        assert!(parse_gt_log("0 1 60\n1 0 0 0\n0 1 0 0\n0 0 1 x\n0 0 0 1\n", "t").is_err());
        assert!(parse_gt_log("0 1 60\n2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "t").is_err());
    }
}
