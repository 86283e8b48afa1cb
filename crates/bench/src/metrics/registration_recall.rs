//! The official 3DMatch registration recall (PRED `lib/benchmark.py`; ../shared/SPEC.md §4.1
//! step 9) and its `gt.info` reader (§6.1).
//!
//! For each ground-truth pair `(i, j)` with `j − i > 1`: `E = inv(T_gt) · T_est`,
//! `ξ = [t_E; q_E.x, q_E.y, q_E.z]` with `q_E` the unit quaternion `(w, x, y, z)` of `R_E`
//! taken with `w ≥ 0` (nibabel's `mat2quat`); the pair succeeds iff
//! `ξᵀ Σ ξ / Σ[0,0] ≤ 0.2²`, Σ the pair's 6×6 information matrix. Recall = successes /
//! (ground-truth pairs with `j − i > 1`); a pair without an estimate is a failure.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use msreg_io::gt_log::GtPair;
use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::error::{Error, Result};

/// The RMSE bound of the official recall, metres: success iff `ξᵀΣξ / Σ[0,0] ≤ 0.2²`.
pub const RR_RMSE_THRESHOLD_M: f64 = 0.2;

/// One record of a `gt.info`.
#[derive(Debug, Clone, PartialEq)]
pub struct GtInfo {
    /// First fragment of the pair (the frame `gt.log` maps into).
    pub i: usize,
    /// Second fragment of the pair.
    pub j: usize,
    /// The number of fragments of the scene, as the file states it.
    pub n_fragments: usize,
    /// The 6×6 information matrix Σ of the pair.
    pub information: Matrix6<f64>,
}

/// Reads a `gt.info` file.
///
/// # Errors
/// [`Error::Io`] if it cannot be read, [`Error::Parse`] as [`parse_gt_info`].
pub fn read_gt_info(path: &Path) -> Result<Vec<GtInfo>> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    parse_gt_info(&text, &path.to_string_lossy())
}

/// Parses the text of a `gt.info`: repeated 7-line records, a header `i j n` then 6 rows of
/// 6 numbers (tab- or space-separated; blank lines are skipped). `name` is used in errors.
///
/// # Errors
/// [`Error::Parse`] (with the 1-based line) for a header without exactly three integers, a
/// truncated record, a row without six numbers or a non-finite entry.
pub fn parse_gt_info(text: &str, name: &str) -> Result<Vec<GtInfo>> {
    let parse_error =
        |line: usize, message: String| Error::Parse { path: PathBuf::from(name), line, message };
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let mut records = Vec::new();
    while let Some((header_no, header)) = lines.next() {
        let ids: Vec<usize> = header
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| parse_error(header_no + 1, format!("record header `{header}`: {e}")))?;
        let [i, j, n_fragments] = ids[..] else {
            return Err(parse_error(
                header_no + 1,
                format!("record header `{header}` must be `i j n`"),
            ));
        };
        let mut information = Matrix6::zeros();
        for r in 0..6 {
            let (row_no, row) = lines.next().ok_or_else(|| {
                parse_error(
                    header_no + 1,
                    format!("record {i} {j} truncated: {r} of 6 matrix rows"),
                )
            })?;
            let values: Vec<f64> = row
                .split_whitespace()
                .map(str::parse)
                .collect::<std::result::Result<_, _>>()
                .map_err(|e| {
                    parse_error(row_no + 1, format!("matrix row `{}`: {e}", row.trim()))
                })?;
            if values.len() != 6 {
                return Err(parse_error(
                    row_no + 1,
                    format!("matrix row has {} values, expected 6", values.len()),
                ));
            }
            if values.iter().any(|v| !v.is_finite()) {
                return Err(parse_error(row_no + 1, "non-finite matrix entry".into()));
            }
            for (c, v) in values.into_iter().enumerate() {
                information[(r, c)] = v;
            }
        }
        records.push(GtInfo { i, j, n_fragments, information });
    }
    Ok(records)
}

/// `ξᵀ Σ ξ / Σ[0,0]` for `E = inv(t_gt) · t_est` (the squared RMSE the information matrix
/// predicts), with `ξ` as in the module docs.
///
/// # Errors
/// [`Error::InvalidInput`] if `Σ[0,0]` is not positive and finite.
pub fn information_error(
    t_est: &Isometry3<f64>,
    t_gt: &Isometry3<f64>,
    information: &Matrix6<f64>,
) -> Result<f64> {
    let s00 = information[(0, 0)];
    if !(s00.is_finite() && s00 > 0.0) {
        return Err(Error::InvalidInput {
            what: "information",
            reason: format!("Σ[0,0] = {s00} is not positive"),
        });
    }
    let e = t_gt.inverse() * t_est;
    let q = e.rotation;
    // nibabel's mat2quat returns the quaternion with w ≥ 0.
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    let t = e.translation.vector;
    let xi = Vector6::new(t.x, t.y, t.z, sign * q.i, sign * q.j, sign * q.k);
    Ok((xi.transpose() * information * xi)[(0, 0)] / s00)
}

/// The outcome of [`registration_recall`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecallReport {
    /// Ground-truth pairs with `j − i > 1`, the denominator.
    pub evaluated: usize,
    /// Of those, pairs with `ξᵀΣξ / Σ[0,0] ≤ 0.2²`.
    pub successes: usize,
    /// Of those, pairs without an estimate (counted as failures).
    pub missing: usize,
    /// `successes / evaluated`.
    pub recall: f64,
}

/// The official 3DMatch registration recall of one scene.
///
/// `gt` is the scene's `gt.log` (`t_i_from_j`), `info` its `gt.info`, and `estimates` maps
/// `(i, j)` to the estimated `t_i_from_j` (the same convention as `gt.log`). Only pairs with
/// `j − i > 1` are evaluated; pairs absent from `estimates` are failures.
///
/// # Errors
/// [`Error::InvalidInput`] if no ground-truth pair has `j − i > 1`, if an evaluated pair has no
/// `gt.info` record, or if a record's `Σ[0,0]` is not positive.
pub fn registration_recall(
    gt: &[GtPair],
    info: &[GtInfo],
    estimates: &HashMap<(usize, usize), Isometry3<f64>>,
) -> Result<RecallReport> {
    let info_by_pair: HashMap<(usize, usize), &Matrix6<f64>> =
        info.iter().map(|r| ((r.i, r.j), &r.information)).collect();
    let (mut evaluated, mut successes, mut missing) = (0, 0, 0);
    for pair in gt.iter().filter(|p| p.j > p.i + 1) {
        evaluated += 1;
        let sigma = info_by_pair.get(&(pair.i, pair.j)).ok_or_else(|| Error::InvalidInput {
            what: "info",
            reason: format!("no gt.info record for pair {} {}", pair.i, pair.j),
        })?;
        let Some(t_est) = estimates.get(&(pair.i, pair.j)) else {
            missing += 1;
            continue;
        };
        let err = information_error(t_est, &pair.t_i_from_j, sigma)?;
        if err <= RR_RMSE_THRESHOLD_M * RR_RMSE_THRESHOLD_M {
            successes += 1;
        }
    }
    if evaluated == 0 {
        return Err(Error::InvalidInput {
            what: "gt",
            reason: "no ground-truth pair with j − i > 1".into(),
        });
    }
    Ok(RecallReport { evaluated, successes, missing, recall: successes as f64 / evaluated as f64 })
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    fn record(i: usize, j: usize, sigma: &Matrix6<f64>) -> String {
        let mut s = format!("{i}\t {j}\t 60\t\n");
        for r in 0..6 {
            let row: Vec<String> = (0..6).map(|c| format!(" {:.8e}", sigma[(r, c)])).collect();
            s.push_str(&row.join("\t"));
            s.push('\n');
        }
        s
    }

    fn gt_pair(i: usize, j: usize, t: Isometry3<f64>) -> GtPair {
        GtPair { i, j, n_fragments: 60, t_i_from_j: t }
    }

    /// Σ_a: Σ00 = 4, Σ11 = 2, Σ01 = Σ10 = 1, otherwise the identity.
    /// Σ_b: Σ00 = 1, Σ55 = 0.1, Σ05 = Σ50 = 0.2, otherwise the identity.
    fn sigmas() -> (Matrix6<f64>, Matrix6<f64>) {
        let mut a = Matrix6::identity();
        a[(0, 0)] = 4.0;
        a[(1, 1)] = 2.0;
        a[(0, 1)] = 1.0;
        a[(1, 0)] = 1.0;
        let mut b = Matrix6::identity();
        b[(5, 5)] = 0.1;
        b[(0, 5)] = 0.2;
        b[(5, 0)] = 0.2;
        (a, b)
    }

    #[test]
    fn hand_computed_recall_on_a_small_gt_info() {
        let (sa, sb) = sigmas();
        let text = [
            record(0, 1, &sa),
            record(0, 2, &sa),
            record(0, 3, &sb),
            record(0, 4, &sb),
            record(1, 5, &sb),
        ]
        .concat();
        let info = parse_gt_info(&text, "small.info").unwrap();
        assert_eq!(info.len(), 5);
        assert_eq!(info[2].information, sb);

        let rot90 = Isometry3::new(Vector3::new(0.5, 0.0, 0.0), Vector3::z() * 90f64.to_radians());
        let gt = vec![
            gt_pair(0, 1, Isometry3::identity()),
            gt_pair(0, 2, rot90),
            gt_pair(0, 3, Isometry3::identity()),
            gt_pair(0, 4, Isometry3::identity()),
            gt_pair(1, 5, Isometry3::identity()),
        ];
        let mut est = HashMap::new();
        // (0,1) is consecutive: never evaluated, even when wrong.
        est.insert((0, 1), Isometry3::translation(9.0, 0.0, 0.0));
        // (0,2): T_est = T_gt · translation(0.1, 0.1, 0), so E = translation(0.1, 0.1, 0):
        // ξ = (0.1, 0.1, 0, 0, 0, 0), ξᵀΣ_aξ = 4·0.01 + 2·0.01 + 2·1·0.01 = 0.08,
        // / Σ00 = 0.02 ≤ 0.04 → success.
        est.insert((0, 2), rot90 * Isometry3::translation(0.1, 0.1, 0.0));
        // (0,3): E = translation (0.1, 0, 0) and a rotation of 300° about z, stored with
        // w = cos 150° < 0. With w ≥ 0: q = (cos 30°, 0, 0, −sin 30°), ξ = (0.1, 0, 0, 0, 0, −0.5),
        // ξᵀΣ_bξ = 0.01 + 0.1·0.25 + 2·0.2·0.1·(−0.5) = 0.01 + 0.025 − 0.02 = 0.015 → success.
        // (With the other sign it would be 0.055 > 0.04, a failure.)
        let q300 = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            150f64.to_radians().cos(),
            0.0,
            0.0,
            150f64.to_radians().sin(),
        ));
        assert!(q300.w < 0.0);
        est.insert((0, 3), Isometry3::from_parts(Translation3::new(0.1, 0.0, 0.0), q300));
        // (0,4): E = translation (0.3, 0, 0): 0.09 / 1 > 0.04 → failure.
        est.insert((0, 4), Isometry3::translation(0.3, 0.0, 0.0));
        // (1,5): no estimate → failure.

        let e2 = information_error(&est[&(0, 2)], &rot90, &sa).unwrap();
        assert!((e2 - 0.02).abs() < 1e-12, "{e2}");
        let e3 = information_error(&est[&(0, 3)], &Isometry3::identity(), &sb).unwrap();
        assert!((e3 - 0.015).abs() < 1e-12, "{e3}");

        let r = registration_recall(&gt, &info, &est).unwrap();
        assert_eq!((r.evaluated, r.successes, r.missing), (4, 2, 1));
        assert!((r.recall - 0.5).abs() < 1e-15);
    }

    #[test]
    fn reports_errors_with_line_numbers() {
        let (sa, _) = sigmas();
        let good = record(0, 2, &sa);
        let mut lines: Vec<&str> = good.lines().collect();
        lines[4] = "1 2 3 x 5 6";
        let err = parse_gt_info(&lines.join("\n"), "bad.info").unwrap_err().to_string();
        assert!(err.starts_with("bad.info:5:"), "{err}");
        lines[4] = "1 2 3";
        let err = parse_gt_info(&lines.join("\n"), "bad.info").unwrap_err().to_string();
        assert!(err.contains(":5:") && err.contains("3 values"), "{err}");
        let err = parse_gt_info(&lines[..3].join("\n"), "t").unwrap_err().to_string();
        assert!(err.contains(":1:") && err.contains("truncated"), "{err}");
        assert!(parse_gt_info("0 1\n", "t").is_err());
        assert!(parse_gt_info("", "t").unwrap().is_empty());
    }

    #[test]
    fn rejects_missing_records_and_no_evaluated_pair() {
        let (sa, _) = sigmas();
        let info = parse_gt_info(&record(0, 2, &sa), "t").unwrap();
        let none = HashMap::new();
        let consecutive = [gt_pair(0, 1, Isometry3::identity())];
        assert!(registration_recall(&consecutive, &info, &none).is_err());
        let unknown = [gt_pair(3, 9, Isometry3::identity())];
        assert!(registration_recall(&unknown, &info, &none).is_err());
        assert!(
            information_error(&Isometry3::identity(), &Isometry3::identity(), &Matrix6::zeros())
                .is_err()
        );
    }

    /// The real redkitchen `gt.info` (../shared/data): one record per `gt.log` pair, symmetric
    /// information matrices whose first entry is the fragment's point count.
    #[test]
    fn parses_the_real_redkitchen_gt_info() {
        let dir = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/3dmatch/7-scenes-redkitchen"
        ));
        if !dir.join("gt.info").is_file() {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true but {} is missing",
                dir.join("gt.info").display()
            );
            println!("skipped: no {}", dir.join("gt.info").display());
            return;
        }
        let info = read_gt_info(&dir.join("gt.info")).unwrap();
        let gt = msreg_io::gt_log::read_gt_log(&dir.join("gt.log")).unwrap();
        assert_eq!(info.len(), gt.len());
        assert!(
            info.iter()
                .zip(&gt)
                .all(|(a, b)| (a.i, a.j, a.n_fragments) == (b.i, b.j, b.n_fragments))
        );
        assert_eq!((info[0].i, info[0].j, info[0].n_fragments), (0, 1, 60));
        assert_eq!(info[0].information[(0, 0)], 5000.0);
        assert_eq!(info[0].information[(0, 4)], 1.08436729e+04);
        for r in &info {
            assert!(r.information[(0, 0)] > 0.0);
            assert!((r.information - r.information.transpose()).abs().max() < 1e-6);
        }
        // The ground truth itself has zero error and recall 1.
        let est: HashMap<_, _> = gt.iter().map(|p| ((p.i, p.j), p.t_i_from_j)).collect();
        let r = registration_recall(&gt, &info, &est).unwrap();
        assert_eq!(r.successes, r.evaluated);
    }
}
