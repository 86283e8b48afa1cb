//! An explicit pair list, for folders that follow no benchmark layout (a moved copy of a
//! fragment, pairs converted from arrays): one problem per line,
//! `scene src tgt T_tgt_from_src.txt [sensors=SRC,TGT]`, paths relative to the data root, `#`
//! comments. The ground-truth file is a 4×4 matrix (`msreg_io::read_transform`). Where each
//! cloud's sensor was is unknown unless `sensors=` says, each of `SRC` and `TGT` being
//! `origin` (the file is in its sensor's frame) or `unknown`.

use std::path::Path;

use msreg_io::read_transform;
use nalgebra::Point3;

use super::{CloudSource, EvalPair, Fragment, PairList, file_name, read_text};
use crate::error::{Error, Result};

/// The pairs of the list file `list` (paths in it relative to `root`); pairs with an absent
/// file are skipped.
///
/// # Errors
/// [`Error::Io`] if the list cannot be read, [`Error::Parse`] for a line without 4 fields
/// (or 5, the last a valid `sensors=`), [`Error::File`] for a malformed ground-truth matrix.
pub fn load(root: &Path, list_path: &Path) -> Result<PairList> {
    let text = read_text(list_path)?;
    let mut list = PairList::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        let parse_error =
            |message: String| Error::Parse { path: list_path.to_path_buf(), line: n + 1, message };
        let (scene, src, tgt, gt, sensors) = match fields[..] {
            [scene, src, tgt, gt] => (scene, src, tgt, gt, [None, None]),
            [scene, src, tgt, gt, sensors] => {
                (scene, src, tgt, gt, parse_sensors(sensors).map_err(parse_error)?)
            }
            _ => {
                return Err(parse_error(format!(
                    "{} fields, expected `scene src tgt gt [sensors=SRC,TGT]`",
                    fields.len()
                )));
            }
        };
        let (src_path, tgt_path, gt_path) = (root.join(src), root.join(tgt), root.join(gt));
        let missing: Vec<String> = [&src_path, &tgt_path, &gt_path]
            .into_iter()
            .filter(|p| !p.is_file())
            .map(|p| p.display().to_string())
            .collect();
        if !missing.is_empty() {
            list.skip(scene, format!("line {}", n + 1), format!("{} missing", missing.join(", ")));
            continue;
        }
        let fragment = |path: &Path, sensor_in_file| Fragment {
            id: file_name(path),
            source: CloudSource::File(path.to_path_buf()),
            t_applied: None,
            edits: Vec::new(),
            sensor_in_file,
        };
        list.pairs.push(EvalPair {
            scene: scene.to_owned(),
            pair_id: format!("{}_{}", file_name(&tgt_path), file_name(&src_path)),
            src: fragment(&src_path, sensors[0]),
            tgt: fragment(&tgt_path, sensors[1]),
            t_tgt_from_src: read_transform(&gt_path)?,
            information: None,
            consecutive: false,
        });
    }
    Ok(list)
}

/// The sensor positions of `sensors=SRC,TGT`, in each file's frame.
fn parse_sensors(field: &str) -> std::result::Result<[Option<Point3<f64>>; 2], String> {
    let bad = || format!("`{field}`: expected `sensors=SRC,TGT`, each `origin` or `unknown`");
    let value = field.strip_prefix("sensors=").ok_or_else(bad)?;
    let one = |name: &str| match name {
        "origin" => Ok(Some(Point3::origin())),
        "unknown" => Ok(None),
        _ => Err(bad()),
    };
    match value.split(',').collect::<Vec<_>>()[..] {
        [src, tgt] => Ok([one(src)?, one(tgt)?]),
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensors_are_unknown_unless_the_line_says() {
        assert_eq!(parse_sensors("sensors=origin,unknown"), Ok([Some(Point3::origin()), None]));
        assert_eq!(parse_sensors("sensors=unknown,origin"), Ok([None, Some(Point3::origin())]));
        for bad in ["sensors=origin", "sensors=origin,far", "origin,origin", "sensors=,"] {
            assert!(parse_sensors(bad).is_err(), "{bad}");
        }
    }
}
