//! Supervised pairs with poses (3DMatch-style folders with `gt.log`), for users who have
//! ground truth (../shared/SPEC.md §2.2, §3.4).

use std::path::{Path, PathBuf};

use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::ports::{PairSource, TrainingPair};
use msreg_geometry::{Correspondence, PointCloud};
use msreg_io::gt_log::read_gt_log;
use msreg_io::read_cloud;
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use rand::seq::SliceRandom as _;
use serde::Deserialize;

use super::cache::BaseCache;
use super::{check_index, pair_rng};
use crate::error::{Error, Result, invalid};
use crate::param::{ValidRange, check};
use crate::presets::{GridSpec, TransformSpec};
use crate::tracked::TrackedCloud;
use crate::transforms::{Compose, GridSampling, Transform as _};

/// Configuration of [`SupervisedPairs`] (`configs/udge/3dmatch-supervised.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisedConfig {
    /// A name for reports.
    pub name: String,
    /// Applied to every fragment first (grid 0.02 mean).
    pub pre_grid: Option<GridSpec>,
    /// A source point's positive is its nearest aligned target point within this, metres.
    pub max_dist_overlap_m: f32,
    /// Pairs whose matched fraction of source points is not above this are rejected.
    pub min_overlap_ratio: f64,
    /// Positives kept per pair after augmentation.
    pub max_pairs: usize,
    /// The train transform, applied to each side independently.
    pub augment: Vec<TransformSpec>,
}

impl SupervisedConfig {
    /// The committed 3DMatch preset (`fragment3dmatch.yaml`).
    ///
    /// # Errors
    /// Never for the committed file (a test loads it).
    pub fn three_dmatch() -> Result<Self> {
        Self::from_toml(
            include_str!("../../../../configs/udge/3dmatch-supervised.toml"),
            "3dmatch-supervised",
        )
    }

    /// Parses and validates TOML text.
    ///
    /// # Errors
    /// [`Error::ConfigParse`] or [`Error::InvalidConfig`].
    pub fn from_toml(text: &str, name: &str) -> Result<Self> {
        let config: Self = toml::from_str(text)
            .map_err(|e| Error::ConfigParse { name: name.to_owned(), message: e.to_string() })?;
        config.build()?;
        Ok(config)
    }

    pub(crate) fn build(&self) -> Result<(Option<GridSampling>, Compose)> {
        check("max_dist_overlap_m", f64::from(self.max_dist_overlap_m), ValidRange::POSITIVE)?;
        if !(0.0..1.0).contains(&self.min_overlap_ratio) {
            return Err(invalid("min_overlap_ratio", self.min_overlap_ratio, "must be in [0, 1)"));
        }
        if self.max_pairs == 0 {
            return Err(invalid("max_pairs", 0, "must be at least 1"));
        }
        let grid = self.pre_grid.map(|g| GridSampling::new(g.voxel_m, g.mode)).transpose()?;
        let steps = self
            .augment
            .iter()
            .enumerate()
            .map(|(i, s)| s.build(&format!("augment[{i}]")))
            .collect::<Result<Vec<_>>>()?;
        Ok((grid, Compose::new(steps)))
    }
}

/// Prepared fragment pairs kept in memory (two pre-gridded fragments and their positives
/// each: about 1 MB for 3DMatch).
const CACHED_PAIRS: usize = 8;

/// A pair's fragments after the pre-grid, with their positives and overlap: what does not
/// depend on the seed.
#[derive(Debug)]
struct Prepared {
    src: TrackedCloud,
    tgt: TrackedCloud,
    positives: Vec<Correspondence>,
    overlap: f64,
}

/// One listed pair.
#[derive(Debug, Clone, PartialEq)]
struct Item {
    scene: PathBuf,
    /// The target fragment (`i` of the record).
    tgt: usize,
    /// The source fragment (`j`).
    src: usize,
    t_tgt_from_src: Isometry3<f64>,
}

/// A supervised pair with what its sides went through.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisedSample {
    /// The pair; `t_tgt_from_src` is set when the augmentation kept both sides rigid.
    pub pair: TrainingPair,
    /// Matched source points / source points, before augmentation.
    pub overlap: f64,
    /// The affine map from the source fragment's (pre-gridded) frame to the source cloud.
    pub t_src_from_fragment: Matrix4<f64>,
    /// The same for the target.
    pub t_tgt_from_fragment: Matrix4<f64>,
    /// The ground truth between the fragments, `p_tgt = T p_src`.
    pub t_fragments: Isometry3<f64>,
}

/// The pairs of `gt.log` files whose fragments (`cloud_bin_<k>.ply`) are present: source =
/// fragment `j`, target = fragment `i`, `p_i = M p_j` (../shared/SPEC.md §6.1).
#[derive(Debug)]
pub struct SupervisedPairs {
    items: Vec<Item>,
    config: SupervisedConfig,
    pre_grid: Option<GridSampling>,
    augment: Compose,
    cache: BaseCache<Prepared>,
}

impl SupervisedPairs {
    /// `root` is one scene folder with a `gt.log`, or a folder of such scene folders.
    /// Records naming an absent fragment are skipped (and counted in a `tracing` message).
    ///
    /// # Errors
    /// [`Error::Io`] / [`Error::File`] for unreadable folders or `gt.log` files,
    /// [`Error::NoData`] when no listed pair has both fragments, and
    /// [`Error::InvalidConfig`] for a bad configuration.
    pub fn open(root: &Path, config: SupervisedConfig) -> Result<Self> {
        let (pre_grid, augment) = config.build()?;
        let mut scenes = Vec::new();
        if root.join("gt.log").is_file() {
            scenes.push(root.to_path_buf());
        } else {
            let io = |source| Error::Io { path: root.to_path_buf(), source };
            for entry in std::fs::read_dir(root).map_err(io)? {
                let path = entry.map_err(io)?.path();
                if path.join("gt.log").is_file() {
                    scenes.push(path);
                }
            }
            scenes.sort();
        }
        let mut items = Vec::new();
        let mut skipped = 0usize;
        for scene in scenes {
            for rec in read_gt_log(&scene.join("gt.log"))? {
                if fragment_path(&scene, rec.i).is_file() && fragment_path(&scene, rec.j).is_file()
                {
                    items.push(Item {
                        scene: scene.clone(),
                        tgt: rec.i,
                        src: rec.j,
                        t_tgt_from_src: rec.t_i_from_j,
                    });
                } else {
                    skipped += 1;
                }
            }
        }
        if skipped > 0 {
            tracing::info!(root = %root.display(), skipped, kept = items.len(), "gt.log pairs with an absent fragment skipped");
        }
        if items.is_empty() {
            return Err(Error::NoData {
                path: root.to_path_buf(),
                what: "no gt.log pair with both fragments present".into(),
            });
        }
        Ok(Self { items, config, pre_grid, augment, cache: BaseCache::new(CACHED_PAIRS) })
    }

    /// Pair `index` under `seed`, with its maps.
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`], [`Error::File`] for unreadable fragments,
    /// [`Error::InsufficientOverlap`] when the pair overlaps too little, and transform errors.
    pub fn sample(&self, index: usize, seed: u64) -> Result<SupervisedSample> {
        check_index(index, self.items.len())?;
        let item = &self.items[index];
        let prepared = self.cache.get_or_load(index, || self.prepare(item))?;
        if prepared.overlap <= self.config.min_overlap_ratio {
            return Err(Error::InsufficientOverlap {
                pair: format!("{} {}-{}", item.scene.display(), item.tgt, item.src),
                overlap: prepared.overlap,
                min: self.config.min_overlap_ratio,
            });
        }
        let mut rng = pair_rng(seed, index);
        let (pair, t_src_from_fragment, t_tgt_from_fragment) = augment_posed_pair(
            prepared.src.clone(),
            prepared.tgt.clone(),
            &prepared.positives,
            &item.t_tgt_from_src,
            &self.augment,
            self.config.max_pairs,
            &mut rng,
        )?;
        Ok(SupervisedSample {
            pair,
            overlap: prepared.overlap,
            t_src_from_fragment,
            t_tgt_from_fragment,
            t_fragments: item.t_tgt_from_src,
        })
    }

    /// Reads and pre-grids both fragments and finds the positives under the ground truth.
    fn prepare(&self, item: &Item) -> Result<Prepared> {
        let load = |k: usize| -> Result<TrackedCloud> {
            let cloud = TrackedCloud::new(read_cloud(&fragment_path(&item.scene, k))?)?;
            let gridded = match &self.pre_grid {
                // Independent of the pair seed, so that the cached fragments serve every
                // seed (mean mode draws nothing).
                Some(g) => {
                    use rand::SeedableRng as _;
                    g.apply(cloud, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))?
                }
                None => cloud,
            };
            TrackedCloud::new(gridded.into_parts().0)
        };
        let src = load(item.src)?;
        let tgt = load(item.tgt)?;
        let positives = aligned_positives(
            src.cloud(),
            tgt.cloud(),
            &item.t_tgt_from_src,
            self.config.max_dist_overlap_m,
        )?;
        let overlap = positives.len() as f64 / src.len() as f64;
        Ok(Prepared { src, tgt, positives, overlap })
    }

    /// The fragment pair `(target i, source j)` of pair `index`.
    pub fn fragments(&self, index: usize) -> Option<(usize, usize)> {
        self.items.get(index).map(|it| (it.tgt, it.src))
    }
}

fn fragment_path(scene: &Path, k: usize) -> PathBuf {
    scene.join(format!("cloud_bin_{k}.ply"))
}

/// Augments each side of a posed pair independently and carries the positives `found`
/// (indices of `src` / `tgt`) through by id, keeping at most `max_pairs` of them. Returns the
/// pair (its `t_tgt_from_src` set when both augmentations were rigid) and each side's affine
/// map from its input frame.
pub(crate) fn augment_posed_pair(
    src: TrackedCloud,
    tgt: TrackedCloud,
    found: &[Correspondence],
    t_tgt_from_src: &Isometry3<f64>,
    augment: &Compose,
    max_pairs: usize,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<(TrainingPair, Matrix4<f64>, Matrix4<f64>)> {
    let (n_src, n_tgt) = (src.len(), tgt.len());
    let s = augment.apply(src, rng)?;
    let t = augment.apply(tgt, rng)?;
    let (rows_s, rows_t) = (s.rows_by_id(n_src), t.rows_by_id(n_tgt));
    let mut positives: Vec<Correspondence> = found
        .iter()
        .filter_map(|c| {
            let (a, b) = (rows_s[c.src as usize], rows_t[c.tgt as usize]);
            (a != u32::MAX && b != u32::MAX).then_some(Correspondence { src: a, tgt: b })
        })
        .collect();
    if positives.len() > max_pairs {
        positives.shuffle(rng);
        positives.truncate(max_pairs);
    }
    let (a_s, a_t) = (*s.t_cloud_from_base(), *t.t_cloud_from_base());
    let relative =
        a_t * t_tgt_from_src.to_homogeneous() * a_s.try_inverse().unwrap_or_else(Matrix4::identity);
    let pair = TrainingPair {
        src: s.into_parts().0,
        tgt: t.into_parts().0,
        positives,
        t_tgt_from_src: rigid(&relative),
    };
    Ok((pair, a_s, a_t))
}

/// For every source point, its nearest target point within `max_m` after mapping by `t`.
pub(crate) fn aligned_positives(
    src: &PointCloud,
    tgt: &PointCloud,
    t: &Isometry3<f64>,
    max_m: f32,
) -> Result<Vec<Correspondence>> {
    let tree = KdTree3::new(tgt.positions())?;
    let t = t.cast::<f32>();
    Ok(src
        .positions()
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let n = tree.nearest(&(t * p));
            (n.distance_sq <= max_m * max_m)
                .then_some(Correspondence { src: i as u32, tgt: n.index })
        })
        .collect())
}

/// `m` as an isometry if its linear part is a rotation (to 1e-6), else `None`.
fn rigid(m: &Matrix4<f64>) -> Option<Isometry3<f64>> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orthonormal =
        (r.transpose() * r - Matrix3::identity()).amax() < 1e-6 && r.determinant() > 0.0;
    orthonormal.then(|| {
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot)
    })
}

impl PairSource for SupervisedPairs {
    type Error = Error;

    fn len(&self) -> usize {
        self.items.len()
    }

    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair> {
        self.sample(index, seed).map(|s| s.pair)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_detects_scales() {
        let iso = Isometry3::new(
            nalgebra::Vector3::new(1.0, 2.0, 3.0),
            nalgebra::Vector3::new(0.1, 0.2, 0.3),
        );
        let back = rigid(&iso.to_homogeneous()).unwrap();
        assert!((back.to_homogeneous() - iso.to_homogeneous()).amax() < 1e-9);
        let mut scaled = iso.to_homogeneous();
        scaled[(0, 0)] *= 1.1;
        assert!(rigid(&scaled).is_none());
    }

    #[test]
    fn supervised_preset_loads_and_rejects_bad_values() {
        let c = SupervisedConfig::three_dmatch().unwrap();
        assert!((c.min_overlap_ratio - 0.3).abs() < 1e-12);
        let text = include_str!("../../../../configs/udge/3dmatch-supervised.toml");
        assert!(
            SupervisedConfig::from_toml(
                &text.replacen("min_overlap_ratio = 0.3", "min_overlap_ratio = 1.5", 1),
                "t"
            )
            .is_err()
        );
    }
}
