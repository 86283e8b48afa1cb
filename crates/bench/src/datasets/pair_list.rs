//! An explicit pair list, for folders that follow no benchmark layout (a moved copy of a
//! fragment, pairs converted from arrays): one problem per line,
//! `scene src tgt T_tgt_from_src.txt`, paths relative to the data root, `#` comments. The
//! ground-truth file is a 4×4 matrix (`msreg_io::read_transform`).

use std::path::Path;

use msreg_io::read_transform;

use super::{CloudSource, EvalPair, Fragment, PairList, file_name, read_text};
use crate::error::{Error, Result};

/// The pairs of the list file `list` (paths in it relative to `root`); pairs with an absent
/// file are skipped.
///
/// # Errors
/// [`Error::Io`] if the list cannot be read, [`Error::Parse`] for a line without 4 fields,
/// [`Error::File`] for a malformed ground-truth matrix.
pub fn load(root: &Path, list_path: &Path) -> Result<PairList> {
    let text = read_text(list_path)?;
    let mut list = PairList::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        let [scene, src, tgt, gt] = fields[..] else {
            return Err(Error::Parse {
                path: list_path.to_path_buf(),
                line: n + 1,
                message: format!("{} fields, expected `scene src tgt gt`", fields.len()),
            });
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
        let fragment = |path: &Path| Fragment {
            id: file_name(path),
            source: CloudSource::File(path.to_path_buf()),
            t_applied: None,
            edits: Vec::new(),
        };
        list.pairs.push(EvalPair {
            scene: scene.to_owned(),
            pair_id: format!("{}_{}", file_name(&tgt_path), file_name(&src_path)),
            src: fragment(&src_path),
            tgt: fragment(&tgt_path),
            t_tgt_from_src: read_transform(&gt_path)?,
            information: None,
            consecutive: false,
        });
    }
    Ok(list)
}
