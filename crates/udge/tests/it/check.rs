//! The property every UDGE pair must have: its positives are the same physical points.

use msreg_udge::pair::SynthesizedPair;
use msreg_udge::presets::PositiveRule;
use msreg_udge::tracked::TrackedCloud;
use nalgebra::Point3;

/// Float slack for metre-scale coordinates mapped through a rotation and a scale in f32.
const FLOAT_SLACK_M: f64 = 1e-3;

/// Checks every positive of `out` against the base cloud it was made from:
/// 1. the base points of a positive are within `max_dist_m` (and distinct for the
///    reference rule);
/// 2. undoing each side's known map sends each output point to its base point, up to the
///    noise (`noise_m`, the largest displacement the augmentation adds);
/// 3. hence the two ends of a positive, mapped back, are within `max_dist_m` plus twice
///    the noise.
///
/// Returns the mean distance of property 3, for reporting.
pub(crate) fn assert_positives_exact(
    out: &SynthesizedPair,
    base: &TrackedCloud,
    max_dist_m: f64,
    noise_m: f64,
    rule: PositiveRule,
) -> f64 {
    let pair = &out.pair;
    assert!(!pair.positives.is_empty());
    assert!(pair.positives.len() <= 30_000);
    assert_eq!(out.src.base_ids.len(), pair.src.len());
    assert_eq!(out.tgt.base_ids.len(), pair.tgt.len());
    let inv_s = out.src.t_side_from_base.try_inverse().unwrap();
    let inv_t = out.tgt.t_side_from_base.try_inverse().unwrap();
    let base_pos = |id: u32| base.cloud().positions()[id as usize].cast::<f64>();
    let back = |m: &nalgebra::Matrix4<f64>, p: &Point3<f32>| m.transform_point(&p.cast::<f64>());
    let mut sum = 0.0;
    for c in &pair.positives {
        let (ids, idt) = (out.src.base_ids[c.src as usize], out.tgt.base_ids[c.tgt as usize]);
        let d_base = (base_pos(ids) - base_pos(idt)).norm();
        assert!(d_base <= max_dist_m + 1e-6, "{c:?}: base points {d_base} m apart");
        if rule == PositiveRule::RandomNeighbour {
            assert!(d_base > 0.0, "{c:?}: a self-match survived the reference rule");
        }
        let ps = back(&inv_s, &pair.src.positions()[c.src as usize]);
        let pt = back(&inv_t, &pair.tgt.positions()[c.tgt as usize]);
        let es = (ps - base_pos(ids)).norm();
        let et = (pt - base_pos(idt)).norm();
        assert!(es <= noise_m + FLOAT_SLACK_M, "{c:?}: source point {es} m from its base point");
        assert!(et <= noise_m + FLOAT_SLACK_M, "{c:?}: target point {et} m from its base point");
        let d = (ps - pt).norm();
        assert!(
            d <= max_dist_m + 2.0 * noise_m + FLOAT_SLACK_M,
            "{c:?}: {d} m apart after undoing the maps"
        );
        sum += d;
    }
    sum / pair.positives.len() as f64
}
