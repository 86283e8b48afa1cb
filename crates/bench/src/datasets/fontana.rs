//! The point-cloud registration benchmark of Fontana et al. (PCRB; ../shared/SPEC.md §6.2,
//! §6.4): per sequence a problem file `<seq>_global.txt` (or `_local.txt`) with a header line
//! and then `id source target overlap t1 … t12`, the clouds in the sequence folder.
//!
//! The clouds are given in a common ground-truth frame and `t1 … t12` (the top 3 rows of a
//! 4×4 matrix `M`) is the misplacement the benchmark applies to the **source**. So the
//! source fragment carries `t_applied = M` and the ground truth is `t_tgt_from_src = M⁻¹`.
//! The problem file is looked for in the sequence folder (PCRB's layout) and then beside it.

use std::path::{Path, PathBuf};

use msreg_geometry::transform::isometry_from_matrix;
use nalgebra::{Isometry3, Matrix4};

use super::{CloudSource, EvalPair, Fragment, PairList, read_text};
use crate::error::{Error, Result};

/// The 8 ETH sequences of the benchmark.
pub const ETH_SEQUENCES: [&str; 8] = [
    "apartment",
    "hauptgebaude",
    "stairs",
    "plain",
    "gazebo_summer",
    "gazebo_winter",
    "wood_summer",
    "wood_autumn",
];

/// The 3 TUM sequences of the benchmark.
pub const TUM_SEQUENCES: [&str; 3] = ["long_office_household", "pioneer_slam", "pioneer_slam3"];

/// One line of a problem file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The problem's id (unique in the benchmark).
    pub id: String,
    /// The source cloud's file name.
    pub source: String,
    /// The target cloud's file name.
    pub target: String,
    /// The overlap fraction the benchmark states.
    pub overlap: f64,
    /// The misplacement applied to the source.
    pub misplacement: Isometry3<f64>,
}

/// Parses a problem file; `name` is used in errors. A first line starting with `id` is the
/// header; blank lines are skipped.
///
/// # Errors
/// [`Error::Parse`] (with the line) for a line without 16 fields, a non-numeric entry or a
/// misplacement that is not a rigid transform.
pub fn parse_problems(text: &str, name: &str) -> Result<Vec<Problem>> {
    let error =
        |line: usize, message: String| Error::Parse { path: PathBuf::from(name), line, message };
    let mut problems = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() || (n == 0 && fields[0] == "id") {
            continue;
        }
        if fields.len() != 16 {
            return Err(error(n + 1, format!("{} fields, expected 16", fields.len())));
        }
        let number = |k: usize| {
            fields[k].parse::<f64>().map_err(|_| {
                error(n + 1, format!("field {} `{}` is not a number", k + 1, fields[k]))
            })
        };
        let mut m = Matrix4::identity();
        for k in 0..12 {
            m[(k / 4, k % 4)] = number(4 + k)?;
        }
        let misplacement =
            isometry_from_matrix(&m).map_err(|e| error(n + 1, format!("misplacement: {e}")))?;
        problems.push(Problem {
            id: fields[0].to_owned(),
            source: fields[1].to_owned(),
            target: fields[2].to_owned(),
            overlap: number(3)?,
            misplacement,
        });
    }
    Ok(problems)
}

/// The problems of every sequence in `sequences` under `root`; sequences without a problem
/// file and problems whose clouds are absent are skipped.
///
/// # Errors
/// A malformed problem file.
pub fn load(root: &Path, sequences: &[&str], local: bool) -> Result<PairList> {
    let suffix = if local { "local" } else { "global" };
    let mut list = PairList::default();
    for seq in sequences {
        let dir = root.join(seq);
        let file_name = format!("{seq}_{suffix}.txt");
        let Some(problem_file) =
            [dir.join(&file_name), root.join(&file_name)].into_iter().find(|p| p.is_file())
        else {
            list.skip(seq, "sequence", format!("no {file_name}"));
            continue;
        };
        let problems = parse_problems(&read_text(&problem_file)?, &problem_file.to_string_lossy())?;
        for p in problems {
            let (src, tgt) = (dir.join(&p.source), dir.join(&p.target));
            let missing: Vec<String> = [&src, &tgt]
                .into_iter()
                .filter(|f| !f.is_file())
                .map(|f| f.display().to_string())
                .collect();
            if !missing.is_empty() {
                list.skip(
                    seq,
                    format!("problem {}", p.id),
                    format!("{} missing", missing.join(" and ")),
                );
                continue;
            }
            list.pairs.push(EvalPair {
                scene: (*seq).to_owned(),
                pair_id: p.id.clone(),
                src: Fragment {
                    id: p.source.clone(),
                    source: CloudSource::File(src),
                    t_applied: Some(p.misplacement),
                    edits: Vec::new(),
                    sensor_in_file: None,
                },
                tgt: Fragment {
                    id: p.target.clone(),
                    source: CloudSource::File(tgt),
                    t_applied: None,
                    edits: Vec::new(),
                    sensor_in_file: None,
                },
                t_tgt_from_src: p.misplacement.inverse(),
                information: None,
                consecutive: false,
            });
        }
    }
    Ok(list)
}
