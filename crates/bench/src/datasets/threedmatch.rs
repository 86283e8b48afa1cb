//! 3DMatch-style scene folders (../shared/SPEC.md §6.1, §6.3): `*.ply` fragments whose id is
//! the first integer of the file name, a `gt.log` whose record `i j n` + `M` maps fragment
//! `j` into fragment `i`'s frame, and optionally a `gt.info` with the information matrices.
//!
//! A record becomes the pair source = fragment `j`, target = fragment `i`,
//! `t_tgt_from_src = M`, so the estimate of a pair is directly the `T_i_from_j` the official
//! registration recall compares. Scenes without their folder or their `gt.log`, and pairs
//! whose fragments are absent, are skipped and counted.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use msreg_io::gt_log::read_gt_log;
use nalgebra::Point3;

use super::{CloudSource, EvalPair, Fragment, PairList, file_name, first_integer, sorted_files};
use crate::error::Result;
use crate::metrics::read_gt_info;

/// The 8 scenes of the 3DMatch (and 3DLoMatch) test set.
pub const THREEDMATCH_SCENES: [&str; 8] = [
    "7-scenes-redkitchen",
    "sun3d-home_at-home_at_scan1_2013_jan_1",
    "sun3d-home_md-home_md_scan9_2012_sep_30",
    "sun3d-hotel_uc-scan3",
    "sun3d-hotel_umd-maryland_hotel1",
    "sun3d-hotel_umd-maryland_hotel3",
    "sun3d-mit_76_studyroom-76-1studyroom2",
    "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika",
];

/// The 4 scenes of the ETH set of Gojcic et al. (3DSmoothNet).
pub const ETH4_SCENES: [&str; 4] = ["gazebo_summer", "gazebo_winter", "wood_autumn", "wood_summer"];

/// Which scenes and ground-truth files a 3DMatch-style benchmark uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The scene folders, by name.
    pub scenes: Vec<&'static str>,
    /// The pair list in each scene folder.
    pub gt_log: &'static str,
    /// The information matrices beside it (optional in a folder).
    pub gt_info: &'static str,
}

impl Layout {
    /// 3DMatch: `gt.log`, `gt.info`.
    pub fn three_dmatch() -> Self {
        Self { scenes: THREEDMATCH_SCENES.to_vec(), gt_log: "gt.log", gt_info: "gt.info" }
    }

    /// 3DLoMatch: the same scenes with Predator's low-overlap lists, stored beside the
    /// fragments as `gt_3DLoMatch.log` / `gt_3DLoMatch.info` (as in ../shared/data).
    pub fn three_d_lo_match() -> Self {
        Self {
            scenes: THREEDMATCH_SCENES.to_vec(),
            gt_log: "gt_3DLoMatch.log",
            gt_info: "gt_3DLoMatch.info",
        }
    }

    /// ETH 4 scenes: `gt.log`, `gt.info`.
    pub fn eth4() -> Self {
        Self { scenes: ETH4_SCENES.to_vec(), gt_log: "gt.log", gt_info: "gt.info" }
    }
}

/// The pairs of every scene of `layout` under `root`. When `root` itself holds the pair list
/// it is read as one scene (named after the folder), so a single scene can be evaluated.
///
/// # Errors
/// A malformed `gt.log` / `gt.info`, or a folder that cannot be listed.
pub fn load(root: &Path, layout: &Layout) -> Result<PairList> {
    if root.join(layout.gt_log).is_file() {
        return load_scene(root, &file_name(root), layout);
    }
    let mut list = PairList::default();
    for scene in &layout.scenes {
        let dir = root.join(scene);
        if !dir.is_dir() {
            list.skip(scene, "scene", format!("no folder {}", dir.display()));
            continue;
        }
        list.extend(load_scene(&dir, scene, layout)?);
    }
    Ok(list)
}

/// The pairs of one scene folder.
///
/// # Errors
/// As [`load`].
pub fn load_scene(dir: &Path, scene: &str, layout: &Layout) -> Result<PairList> {
    let mut list = PairList::default();
    let gt_path = dir.join(layout.gt_log);
    if !gt_path.is_file() {
        list.skip(scene, "scene", format!("no {}", gt_path.display()));
        return Ok(list);
    }
    let gt = read_gt_log(&gt_path)?;
    let info_path = dir.join(layout.gt_info);
    let info: HashMap<(usize, usize), _> = if info_path.is_file() {
        read_gt_info(&info_path)?.into_iter().map(|r| ((r.i, r.j), r.information)).collect()
    } else {
        list.skip(scene, layout.gt_info, "absent: no official registration recall");
        HashMap::new()
    };
    let fragments = fragment_files(dir)?;
    for pair in gt {
        let (Some(src), Some(tgt)) = (fragments.get(&pair.j), fragments.get(&pair.i)) else {
            let missing: Vec<String> = [pair.j, pair.i]
                .into_iter()
                .filter(|k| !fragments.contains_key(k))
                .map(|k| format!("fragment {k}"))
                .collect();
            list.skip(
                scene,
                format!("pair {} {}", pair.i, pair.j),
                format!("{} missing", missing.join(" and ")),
            );
            continue;
        };
        let fragment = |id: usize, path: &PathBuf| Fragment {
            id: id.to_string(),
            source: CloudSource::File(path.clone()),
            t_applied: None,
            edits: Vec::new(),
            sensor_in_file: Some(Point3::origin()),
        };
        list.pairs.push(EvalPair {
            scene: scene.to_owned(),
            pair_id: format!("{}_{}", pair.i, pair.j),
            src: fragment(pair.j, src),
            tgt: fragment(pair.i, tgt),
            t_tgt_from_src: pair.t_i_from_j,
            information: info.get(&(pair.i, pair.j)).copied(),
            consecutive: pair.j <= pair.i + 1,
        });
    }
    Ok(list)
}

/// The `*.ply` files of `dir` by fragment id (the first integer of the name; the first file
/// in name order wins a tie).
fn fragment_files(dir: &Path) -> Result<HashMap<usize, PathBuf>> {
    let mut by_id = HashMap::new();
    for path in sorted_files(dir)? {
        let is_ply = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply"));
        if let (true, Some(id)) = (is_ply, first_integer(&file_name(&path))) {
            by_id.entry(id).or_insert(path);
        }
    }
    Ok(by_id)
}
