//! The reference pair synthesis (`GeneralFragment.unsupervised_preprocess`,
//! ../shared/SPEC.md §3.2): two independent crops of one cloud, positives from a random
//! ball, then independent augmentation of both sides with the positives tracked through it.

use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::ports::TrainingPair;
use msreg_geometry::{Correspondence, PointCloud};
use nalgebra::Matrix4;
use rand::Rng as _;
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::presets::{BuiltPipeline, PairConfig, PositiveRule, UdgeConfig};
use crate::tracked::TrackedCloud;
use crate::transforms::Transform as _;

/// What one side of a synthesised pair went through, for checking the positives.
#[derive(Debug, Clone, PartialEq)]
pub struct SideTrace {
    /// For every point of the side's cloud, the id of its base point (a row of the cloud
    /// given to [`PairSynthesizer::synthesize`]).
    pub base_ids: Vec<u32>,
    /// The affine map from base coordinates to the side's coordinates (rotations and
    /// scales; noise excluded).
    pub t_side_from_base: Matrix4<f64>,
}

/// A synthesised pair with its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthesizedPair {
    /// The training pair; `t_tgt_from_src` is `None` (the sides differ by an anisotropic
    /// scale, not a rigid motion).
    pub pair: TrainingPair,
    /// The source side's trace.
    pub src: SideTrace,
    /// The target side's trace.
    pub tgt: SideTrace,
    /// Positives found before the augmentation (at least `min_points`).
    pub positives_before_augmentation: usize,
    /// Crop draws it took.
    pub attempts: usize,
}

/// Makes UDGE pairs from one base cloud, as configured.
#[derive(Debug)]
pub struct PairSynthesizer {
    config: UdgeConfig,
    pipeline: BuiltPipeline,
}

impl PairSynthesizer {
    /// Validates `config` and builds its transforms.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first bad field.
    pub fn new(config: UdgeConfig) -> Result<Self> {
        let pipeline = config.build()?;
        Ok(Self { config, pipeline })
    }

    /// The configuration.
    pub fn config(&self) -> &UdgeConfig {
        &self.config
    }

    /// The base cloud pairs are made from: `cloud` after the pre-grid, with fresh ids
    /// `0..n` (and the sensor position, if `cloud` has one). Done once per scan.
    ///
    /// # Errors
    /// [`Error::EmptyCloud`] for an empty cloud, [`Error::Geometry`] if it cannot be
    /// voxelised (non-finite points).
    pub fn prepare_base(&self, cloud: TrackedCloud) -> Result<TrackedCloud> {
        if cloud.is_empty() {
            return Err(Error::EmptyCloud { op: "PairSynthesizer::prepare_base" });
        }
        let sensor = cloud.sensor_m();
        let gridded = match &self.pipeline.pre_grid {
            // The pre-grid uses no randomness in mean mode; a fixed RNG keeps "last" seeded.
            Some(g) => {
                use rand::SeedableRng as _;
                g.apply(cloud, &mut ChaCha8Rng::seed_from_u64(0))?
            }
            None => cloud,
        };
        let (points, _) = gridded.into_parts();
        let base = TrackedCloud::new(points)?;
        Ok(match sensor {
            Some(s) => base.with_sensor(s),
            None => base,
        })
    }

    /// One pair from `base` (a cloud from [`PairSynthesizer::prepare_base`]).
    ///
    /// Redraws the crops until the positives reach `pairs.min_points`, at most
    /// `pairs.max_attempts` times; an attempt whose crop or augmentation removes every
    /// point, or whose positives all vanish in the augmentation, also counts as failed.
    ///
    /// # Errors
    /// [`Error::EmptyCloud`] for an empty base, [`Error::TooFewPairs`] when no attempt
    /// succeeds, and any non-recoverable transform error ([`Error::NoSensor`]).
    pub fn synthesize(&self, base: &TrackedCloud, rng: &mut ChaCha8Rng) -> Result<SynthesizedPair> {
        if base.is_empty() {
            return Err(Error::EmptyCloud { op: "PairSynthesizer::synthesize" });
        }
        let p = &self.config.pairs;
        let mut best = 0;
        for attempt in 1..=p.max_attempts {
            let Some(s) = recoverable(self.pipeline.crop.apply(base.clone(), rng))? else {
                continue;
            };
            let Some(t) = recoverable(self.pipeline.crop.apply(base.clone(), rng))? else {
                continue;
            };
            let found = positives_by_id(&s, &t, p, rng)?;
            best = best.max(found.len());
            if found.len() < p.min_points {
                continue;
            }
            let Some(s) = recoverable(self.pipeline.augment.apply(s, rng))? else { continue };
            let Some(t) = recoverable(self.pipeline.augment.apply(t, rng))? else { continue };
            let mut positives = track(&found, &s, &t, base.len());
            if positives.is_empty() {
                continue;
            }
            if positives.len() > p.max_pairs {
                positives.shuffle(rng);
                positives.truncate(p.max_pairs);
            }
            let trace = |side: &TrackedCloud| SideTrace {
                base_ids: side.ids().to_vec(),
                t_side_from_base: *side.t_cloud_from_base(),
            };
            let (src, tgt) = (trace(&s), trace(&t));
            return Ok(SynthesizedPair {
                pair: TrainingPair {
                    src: s.into_parts().0,
                    tgt: t.into_parts().0,
                    positives,
                    t_tgt_from_src: None,
                },
                src,
                tgt,
                positives_before_augmentation: found.len(),
                attempts: attempt,
            });
        }
        Err(Error::TooFewPairs { attempts: p.max_attempts, best, needed: p.min_points })
    }
}

/// `Ok(None)` for an error a new attempt may avoid (a transform that removed every point).
fn recoverable(r: Result<TrackedCloud>) -> Result<Option<TrackedCloud>> {
    match r {
        Ok(c) => Ok(Some(c)),
        Err(Error::NothingLeft { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Positives between the crops `s` and `t`, as base-id pairs `(src id, tgt id)`: the
/// points of a random ball of `s`, each with a target within `max_dist_overlap_m`.
fn positives_by_id(
    s: &TrackedCloud,
    t: &TrackedCloud,
    p: &PairConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<(u32, u32)>> {
    let sp = s.cloud().positions();
    let q = sp[rng.random_range(0..sp.len())];
    let r = p.block_radius_m.sample(rng) as f32;
    let r2 = r * r;
    let tree = KdTree3::new(t.cloud().positions())?;
    let mut out = Vec::new();
    for (i, a) in sp.iter().enumerate() {
        let d2 = (a - q).norm_squared();
        // The reference's `dist > 0` filter drops the query point itself.
        if d2 == 0.0 || d2 > r2 {
            continue;
        }
        let hit = match p.rule {
            PositiveRule::RandomNeighbour => {
                let near = tree.within_unsorted(a, p.max_dist_overlap_m);
                if near.is_empty() {
                    None
                } else {
                    let pick = near[rng.random_range(0..near.len())];
                    // Both crops are copies of one cloud: a pick at distance 0 is the point
                    // itself, which the reference drops.
                    (pick.distance_sq > 0.0).then_some(pick.index)
                }
            }
            PositiveRule::Nearest => {
                let n = tree.nearest(a);
                let max = p.max_dist_overlap_m;
                (n.distance_sq <= max * max).then_some(n.index)
            }
        };
        if let Some(j) = hit {
            out.push((s.ids()[i], t.ids()[j as usize]));
        }
    }
    Ok(out)
}

/// The base-id pairs that survive in both augmented sides, as rows (the last row of a
/// repeated id, as the reference's dict keeps).
fn track(
    pairs: &[(u32, u32)],
    s: &TrackedCloud,
    t: &TrackedCloud,
    n_base: usize,
) -> Vec<Correspondence> {
    let rows_s = s.rows_by_id(n_base);
    let rows_t = t.rows_by_id(n_base);
    pairs
        .iter()
        .filter_map(|&(a, b)| {
            let (src, tgt) = (rows_s[a as usize], rows_t[b as usize]);
            (src != u32::MAX && tgt != u32::MAX).then_some(Correspondence { src, tgt })
        })
        .collect()
}

/// A cloud as a base for [`PairSynthesizer::synthesize`] (ids `0..n`, no sensor).
///
/// # Errors
/// As [`TrackedCloud::new`].
pub fn base_of(cloud: PointCloud) -> Result<TrackedCloud> {
    TrackedCloud::new(cloud)
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use rand::SeedableRng as _;

    use super::*;
    use crate::presets::Preset;
    use crate::transforms::test_clouds::uniform_cube;

    fn modelnet_like() -> UdgeConfig {
        UdgeConfig::preset(Preset::ModelNet).unwrap()
    }

    #[test]
    fn positives_are_exact_after_augmentation() {
        let mut config = modelnet_like();
        // No noise: the positives must then match to float precision.
        config.augment.retain(|s| !matches!(s, crate::presets::TransformSpec::RandomNoise { .. }));
        let synth = PairSynthesizer::new(config).unwrap();
        let base = synth.prepare_base(uniform_cube(40_000, -0.6, 0.6, 1)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let out = synth.synthesize(&base, &mut rng).unwrap();
        assert!(!out.pair.positives.is_empty());
        let inv_s = out.src.t_side_from_base.try_inverse().unwrap();
        let inv_t = out.tgt.t_side_from_base.try_inverse().unwrap();
        for c in &out.pair.positives {
            let a = inv_s.transform_point(&out.pair.src.positions()[c.src as usize].cast::<f64>());
            let b = inv_t.transform_point(&out.pair.tgt.positions()[c.tgt as usize].cast::<f64>());
            let d = (a - b).norm();
            assert!(d <= 0.05 + 1e-5 && d > 0.0, "positive {c:?} at {d} m");
        }
    }

    #[test]
    fn nearest_rule_keeps_self_matches() {
        let mut config = modelnet_like();
        config.pairs.rule = PositiveRule::Nearest;
        config.augment.clear();
        let synth = PairSynthesizer::new(config).unwrap();
        let base = synth.prepare_base(uniform_cube(20_000, -0.6, 0.6, 2)).unwrap();
        let out = synth.synthesize(&base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let in_tgt: std::collections::HashSet<u32> = out.tgt.base_ids.iter().copied().collect();
        let mut same = 0;
        for c in &out.pair.positives {
            let (a, b) = (out.src.base_ids[c.src as usize], out.tgt.base_ids[c.tgt as usize]);
            // Without augmentation, a ball point the target crop also holds matches itself.
            if in_tgt.contains(&a) {
                assert_eq!(a, b);
                same += 1;
            }
        }
        assert!(same > 500, "{same} self-matches");
    }

    #[test]
    fn impossible_min_points_fails_after_the_attempt_cap() {
        let mut config = modelnet_like();
        config.pairs.min_points = 1_000_000;
        config.pairs.max_attempts = 3;
        let synth = PairSynthesizer::new(config).unwrap();
        let base = synth.prepare_base(uniform_cube(5_000, -0.6, 0.6, 2)).unwrap();
        let err = synth.synthesize(&base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap_err();
        assert!(
            matches!(err, Error::TooFewPairs { attempts: 3, needed: 1_000_000, best } if best > 0),
            "{err}"
        );
        let empty = TrackedCloud::new(PointCloud::default()).unwrap();
        assert!(matches!(synth.prepare_base(empty.clone()), Err(Error::EmptyCloud { .. })));
        assert!(matches!(
            synth.synthesize(&empty, &mut ChaCha8Rng::seed_from_u64(1)),
            Err(Error::EmptyCloud { .. })
        ));
        // A single point: every crop keeps it, no ball has a second point.
        let one = base_of(PointCloud::new(vec![Point3::origin()])).unwrap();
        assert!(matches!(
            synth.synthesize(&one, &mut ChaCha8Rng::seed_from_u64(1)),
            Err(Error::TooFewPairs { best: 0, .. })
        ));
    }

    #[test]
    fn capped_at_max_pairs() {
        let mut config = modelnet_like();
        config.pairs.max_pairs = 100;
        config.augment.clear();
        let synth = PairSynthesizer::new(config).unwrap();
        let base = synth.prepare_base(uniform_cube(20_000, -0.6, 0.6, 2)).unwrap();
        let out = synth.synthesize(&base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(out.pair.positives.len(), 100);
        assert!(out.positives_before_augmentation >= 500);
    }
}
