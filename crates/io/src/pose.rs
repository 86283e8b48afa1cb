//! Pose text files: a single 4×4 matrix (`T_*.txt`), named pose lists (the bunny scans'
//! `poses_world_from_scan.txt`) and libpointmatcher's `carCloudList.csv`.

use std::path::Path;

use msreg_geometry::Error as GeometryError;
use msreg_geometry::transform::isometry_from_matrix;
use nalgebra::{Isometry3, Matrix4};

use crate::error::{Error, Result};
use crate::limits::MAX_FILE_BYTES;
use crate::parse_error;

/// Whether a text line carries data (not blank, not a `#` comment).
fn is_content(line: &str) -> bool {
    let t = line.trim();
    !t.is_empty() && !t.starts_with('#')
}

fn numbers(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty())
}

/// The rigid transform of a homogeneous matrix, named `what` in errors.
fn rigid(values: &[f64], name: &str, what: &str) -> Result<Isometry3<f64>> {
    let m = Matrix4::from_row_slice(values);
    isometry_from_matrix(&m).map_err(|e| match e {
        GeometryError::InvalidParameter { reason, .. } => {
            parse_error(name, format!("{what}: not a rigid transform: {reason}"))
        }
        other => other.into(),
    })
}

/// Parses a transform written as a 4×4 row-major matrix (16 numbers separated by whitespace
/// or commas, over any lines; a 3×4 matrix of 12 numbers gets the row `0 0 0 1`). Blank lines
/// and lines starting with `#` are ignored; `name` is used in errors only.
///
/// # Errors
/// [`Error::Parse`] for a non-numeric token, a count other than 12 or 16, or a matrix that is
/// not a rigid transform within [`msreg_geometry::transform::ORTHONORMAL_TOLERANCE`].
pub fn parse_transform(text: &str, name: &str) -> Result<Isometry3<f64>> {
    let mut values = Vec::with_capacity(16);
    for (i, line) in text.lines().enumerate().filter(|(_, l)| is_content(l)) {
        for token in numbers(line) {
            let v = token.parse::<f64>().map_err(|_| {
                parse_error(name, format!("line {}: `{token}` is not a number", i + 1))
            })?;
            if values.len() == 16 {
                return Err(parse_error(name, "more than 16 numbers: expected a 4×4 matrix"));
            }
            values.push(v);
        }
    }
    match values.len() {
        16 => {}
        12 => values.extend_from_slice(&[0.0, 0.0, 0.0, 1.0]),
        n => {
            return Err(parse_error(
                name,
                format!("{n} numbers, expected 16 (a 4×4 matrix) or 12 (3×4)"),
            ));
        }
    }
    rigid(&values, name, "the matrix")
}

/// Reads a transform file ([`parse_transform`]).
///
/// # Errors
/// [`Error::Io`] if the file cannot be read, [`Error::TooLarge`] past
/// [`crate::limits::MAX_FILE_BYTES`], otherwise as [`parse_transform`].
pub fn read_transform(path: &Path) -> Result<Isometry3<f64>> {
    parse_transform(&read_text(path)?, &path.display().to_string())
}

/// Parses a named pose list: a name line, then four lines of the 4×4 matrix, repeated (the
/// layout of the bunny scans' `poses_world_from_scan.txt`). Blank and `#` lines are skipped.
///
/// # Errors
/// [`Error::Parse`] for a name line where a matrix row is expected (or the reverse), a row
/// without exactly four numbers, a list that ends inside a matrix, or a matrix that is not
/// rigid.
pub fn parse_named_poses(text: &str, name: &str) -> Result<Vec<(String, Isometry3<f64>)>> {
    let mut poses = Vec::new();
    let mut lines =
        text.lines().enumerate().filter(|(_, l)| is_content(l)).map(|(i, l)| (i + 1, l.trim()));
    while let Some((name_line, pose_name)) = lines.next() {
        if numbers(pose_name).all(|t| t.parse::<f64>().is_ok()) {
            return Err(parse_error(
                name,
                format!("line {name_line}: expected a pose name, found a matrix row"),
            ));
        }
        let mut values = Vec::with_capacity(16);
        for row in 0..4 {
            let Some((line_no, line)) = lines.next() else {
                return Err(parse_error(
                    name,
                    format!("the file ends after row {row} of the matrix of `{pose_name}`"),
                ));
            };
            let parsed: Option<Vec<f64>> = numbers(line).map(|t| t.parse().ok()).collect();
            match parsed {
                Some(r) if r.len() == 4 => values.extend(r),
                _ => {
                    return Err(parse_error(
                        name,
                        format!(
                            "line {line_no}: expected four numbers (row {row} of `{pose_name}`)"
                        ),
                    ));
                }
            }
        }
        poses.push((
            pose_name.to_owned(),
            rigid(&values, name, &format!("the pose `{pose_name}` (line {name_line})"))?,
        ));
    }
    Ok(poses)
}

/// Reads a named pose list file ([`parse_named_poses`]).
///
/// # Errors
/// [`Error::Io`], [`Error::TooLarge`], otherwise as [`parse_named_poses`].
pub fn read_named_poses(path: &Path) -> Result<Vec<(String, Isometry3<f64>)>> {
    parse_named_poses(&read_text(path)?, &path.display().to_string())
}

/// A named pose list in the layout [`parse_named_poses`] reads: per pose its name on one
/// line, then the four rows of its 4×4 matrix, each number in the shortest form that reads
/// back to the same `f64`.
///
/// # Errors
/// [`Error::Parse`] for a name that is empty, spans lines, or reads as a matrix row (it
/// would not parse back).
pub fn format_named_poses(poses: &[(String, Isometry3<f64>)]) -> Result<String> {
    let mut text = String::new();
    for (pose_name, pose) in poses {
        let bad_name = pose_name.trim().is_empty()
            || pose_name.trim() != pose_name
            || pose_name.contains('\n')
            || pose_name.starts_with('#')
            || numbers(pose_name).all(|t| t.parse::<f64>().is_ok());
        if bad_name {
            return Err(parse_error(
                "named poses",
                format!("`{pose_name}` cannot be a pose name: it would not read back"),
            ));
        }
        text.push_str(pose_name);
        text.push('\n');
        let m = pose.to_homogeneous();
        for r in 0..4 {
            let row: Vec<String> = (0..4).map(|c| format!("{:?}", m[(r, c)])).collect();
            text.push_str(&row.join(" "));
            text.push('\n');
        }
    }
    Ok(text)
}

/// Writes a named pose list file ([`format_named_poses`]), atomically as
/// [`crate::write_ply`] does.
///
/// # Errors
/// As [`format_named_poses`]; [`Error::Io`] if the file cannot be written.
pub fn write_named_poses(path: &Path, poses: &[(String, Isometry3<f64>)]) -> Result<()> {
    crate::ply_write::write_atomic(path, format_named_poses(poses)?.as_bytes())
}

/// Parses libpointmatcher's pose list CSV (`carCloudList.csv`): a header
/// `reading, gT00, gT01, ..., gT33`, then per row a file name and the 16 entries of its 4×4
/// ground-truth matrix; the entries are matched to the header by name, so any column order
/// works.
///
/// # Errors
/// [`Error::Parse`] for a header without all of `gT00`..`gT33`, a row with a missing or
/// non-numeric entry, or a matrix that is not rigid.
pub fn parse_pose_list_csv(text: &str, name: &str) -> Result<Vec<(String, Isometry3<f64>)>> {
    let mut lines =
        text.lines().enumerate().filter(|(_, l)| is_content(l)).map(|(i, l)| (i + 1, l));
    let Some((header_line, header)) = lines.next() else {
        return Err(parse_error(name, "empty pose list"));
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut entry_column = [0usize; 16];
    for (k, slot) in entry_column.iter_mut().enumerate() {
        let want = format!("gT{}{}", k / 4, k % 4);
        *slot = columns.iter().position(|c| *c == want).ok_or_else(|| {
            parse_error(name, format!("line {header_line}: the header has no `{want}` column"))
        })?;
    }
    let mut poses = Vec::new();
    for (line_no, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let reading = cells.first().copied().unwrap_or_default();
        let mut values = [0.0; 16];
        for (v, &col) in values.iter_mut().zip(&entry_column) {
            let cell = cells.get(col).copied().unwrap_or_default();
            *v = cell.parse().map_err(|_| {
                parse_error(
                    name,
                    format!(
                        "line {line_no}: column {} (`{}`) is `{cell}`, not a number",
                        col + 1,
                        columns.get(col).copied().unwrap_or_default()
                    ),
                )
            })?;
        }
        poses.push((reading.to_owned(), rigid(&values, name, &format!("line {line_no}"))?));
    }
    Ok(poses)
}

/// Reads libpointmatcher's pose list CSV ([`parse_pose_list_csv`]).
///
/// # Errors
/// [`Error::Io`], [`Error::TooLarge`], otherwise as [`parse_pose_list_csv`].
pub fn read_pose_list_csv(path: &Path) -> Result<Vec<(String, Isometry3<f64>)>> {
    parse_pose_list_csv(&read_text(path)?, &path.display().to_string())
}

fn read_text(path: &Path) -> Result<String> {
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_FILE_BYTES {
        return Err(Error::TooLarge {
            path: path.to_path_buf(),
            what: "the file",
            size,
            limit: MAX_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    String::from_utf8(bytes).map_err(|e| {
        parse_error(
            &path.display().to_string(),
            format!("byte {}: not UTF-8 text", e.utf8_error().valid_up_to()),
        )
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};

    #[test]
    fn named_poses_read_back() {
        let turn = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.7, 2.9);
        let poses = vec![
            ("view_000.ply".to_string(), Isometry3::identity()),
            (
                "view_045.ply".to_string(),
                Isometry3::from_parts(Vector3::new(0.3, -1e-7, 2.0).into(), turn),
            ),
        ];
        let text = format_named_poses(&poses).unwrap();
        let back = parse_named_poses(&text, "t").unwrap();
        assert_eq!(back.len(), 2);
        for ((n0, p0), (n1, p1)) in poses.iter().zip(&back) {
            assert_eq!(n0, n1);
            // The numbers read back exactly; the rotation is then re-orthonormalised.
            let gap = (p0.to_homogeneous() - p1.to_homogeneous()).abs().max();
            assert!(gap < 1e-12, "{n0}: {gap}");
        }
        for bad in ["", "1 2 3", "two\nlines", " padded", "#comment"] {
            let list = [(bad.to_string(), Isometry3::identity())];
            assert!(format_named_poses(&list).is_err(), "`{bad}` accepted as a name");
        }
    }

    #[test]
    fn reads_a_half_turn_as_written() {
        // simulate-scans' view from the +y axis (its camera rotation is a half turn), as the
        // command writes it; nalgebra's iterative rotation extraction read it as the identity.
        let text = "view_002.ply\n\
            -1.0 1.5848095757158825e-17 -5.914589856893349e-17 3.250040415429965e-17\n\
            6.123233995736766e-17 0.25881904510252074 -0.9659258262890683 0.5307718793194527\n\
            0.0 -0.9659258262890683 -0.25881904510252074 0.14221989642879665\n\
            0.0 0.0 0.0 1.0\n";
        let pose = parse_named_poses(text, "t").unwrap()[0].1;
        let expected = msreg_geometry::synthetic::look_at(
            nalgebra::Point3::new(0.0, 0.5307718793194527, 0.14221989642879665),
            nalgebra::Point3::origin(),
        );
        assert!(
            rotation_error_deg(&pose, &expected) < 1e-6,
            "{}",
            rotation_error_deg(&pose, &expected)
        );
        assert!(translation_error_m(&pose, &expected) < 1e-9);
    }

    #[test]
    fn parses_whitespace_comma_and_comment_forms() {
        let t = parse_transform("# T\n\n1 0 0 0.5\n0 1 0 0\n0,0,1,-2\n0 0 0 1\n", "t").unwrap();
        assert_eq!(t.translation.vector, Vector3::new(0.5, 0.0, -2.0));
        let t34 = parse_transform("1 0 0 1 0 1 0 2 0 0 1 3", "t").unwrap();
        assert_eq!(t34.translation.vector, Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn rejects_bad_matrices_with_the_file_name() {
        let e = parse_transform("1 0 0 0\n0 1 0 0\n", "t.txt").unwrap_err().to_string();
        assert!(e.starts_with("t.txt: 8 numbers, expected 16"), "{e}");
        let e = parse_transform("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n5\n", "t.txt").unwrap_err();
        assert!(e.to_string().contains("more than 16"), "{e}");
        let e = parse_transform("2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1", "t.txt").unwrap_err();
        assert!(e.to_string().contains("t.txt: the matrix: not a rigid transform"), "{e}");
        let e = parse_transform("1 0 0 x", "t.txt").unwrap_err().to_string();
        assert!(e.contains("line 1: `x`"), "{e}");
    }

    #[test]
    fn parses_named_poses() {
        let text = "a.ply\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n\nb.ply\n\
                    0 -1 0 1\n1 0 0 0\n0 0 1 0\n0 0 0 1\n";
        let poses = parse_named_poses(text, "p").unwrap();
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[1].0, "b.ply");
        let rz = Isometry3::new(Vector3::x(), Vector3::z() * std::f64::consts::FRAC_PI_2);
        assert!(rotation_error_deg(&poses[1].1, &rz) < 1e-5);
        let e = parse_named_poses("a.ply\n1 0 0 0\n0 1 0 0\n", "p").unwrap_err();
        assert!(e.to_string().contains("ends after row 2"), "{e}");
        let e = parse_named_poses("1 0 0 0\n", "p").unwrap_err();
        assert!(e.to_string().contains("line 1: expected a pose name"), "{e}");
        let e = parse_named_poses("a\n1 0 0\n", "p").unwrap_err();
        assert!(e.to_string().contains("line 2: expected four numbers"), "{e}");
    }

    #[test]
    fn parses_the_libpointmatcher_pose_list() {
        let text = "reading, gT00, gT01, gT02, gT03, gT10, gT11, gT12, gT13, gT20, gT21, gT22, \
                    gT23, gT30, gT31, gT32, gT33\n\
                    a.csv, 1, 0, 0, 0,   0, 1, 0, 0,   0, 0, 1, 0,   0, 0, 0, 1\n\
                    b.csv, 1, 0, 0, 0.5,   0, 1, 0, 0,   0, 0, 1, 0,   0, 0, 0, 1\n";
        let poses = parse_pose_list_csv(text, "l").unwrap();
        assert_eq!(poses[1].0, "b.csv");
        assert!(translation_error_m(&poses[1].1, &Isometry3::translation(0.5, 0.0, 0.0)) < 1e-12);
        let e = parse_pose_list_csv("reading, gT00\n", "l").unwrap_err();
        assert!(e.to_string().contains("no `gT01` column"), "{e}");
        let bad = text.replace("0.5", "half");
        let e = parse_pose_list_csv(&bad, "l").unwrap_err().to_string();
        assert!(e.contains("line 3: column 5 (`gT03`) is `half`"), "{e}");
    }
}
