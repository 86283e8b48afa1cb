//! UDGE pairs from real scans: a 3DMatch fragment, an ETH laser scan and a bunny range scan,
//! each with its preset; every positive checked ([`crate::check`]).

use std::path::PathBuf;

use msreg_geometry::ports::PairSource as _;
use msreg_udge::presets::{Preset, UdgeConfig};
use msreg_udge::sources::{Normalization, ScanOptions, SensorPosition, UnlabelledScans};

use crate::check::assert_positives_exact;
use crate::shared_data;

fn source(files: Vec<PathBuf>, preset: Preset, options: ScanOptions) -> UnlabelledScans {
    UnlabelledScans::from_files(files, UdgeConfig::preset(preset).unwrap(), options).unwrap()
}

const METRIC: ScanOptions = ScanOptions {
    sensor: SensorPosition::Origin,
    normalization: Normalization::None,
    cache_scans: 2,
};

fn check_source(name: &str, src: &UnlabelledScans, seeds: &[u64]) {
    let config = src.synthesizer().config();
    let noise = config.max_augment_displacement_m();
    let max_dist = f64::from(config.pairs.max_dist_overlap_m);
    let base = src.base(0).unwrap();
    for &seed in seeds {
        let out = src.synthesize(0, seed).unwrap();
        let mean = assert_positives_exact(&out, &base, max_dist, noise, config.pairs.rule);
        assert!(out.positives_before_augmentation >= config.pairs.min_points);
        println!(
            "{name} seed {seed}: base {} pts, src {} / tgt {} pts, {} positives ({} before \
             augmentation, {} attempts), mean positive distance {mean:.4} m",
            base.len(),
            out.pair.src.len(),
            out.pair.tgt.len(),
            out.pair.positives.len(),
            out.positives_before_augmentation,
            out.attempts
        );
    }
}

#[test]
fn threedmatch_fragment_positives_are_exact() {
    let Some(data) = shared_data() else { return };
    let file = data.join("3dmatch/7-scenes-redkitchen/cloud_bin_0.ply");
    let src = source(vec![file], Preset::ThreeDMatch, METRIC);
    check_source("3dmatch", &src, &[1, 2, 3]);
}

#[test]
fn eth_scan_positives_are_exact() {
    let Some(data) = shared_data() else { return };
    let file = data.join("eth/gazebo_summer/eth_gazebo_summer_Hokuyo_10.ply");
    let src = source(vec![file], Preset::Eth, METRIC);
    check_source("eth", &src, &[1, 2]);
    // The ETH crops drop a sphere of at least 0.4 m around the scan point nearest the
    // sensor (the origin of the local frame): no generated point comes from there.
    let base = src.base(0).unwrap();
    let pts = base.cloud().positions();
    let centre = pts.iter().min_by(|a, b| a.coords.norm().total_cmp(&b.coords.norm())).unwrap();
    let near = pts.iter().filter(|p| (*p - centre).norm() <= 0.4).count();
    assert!(near > 100, "the scan is not dense around its sensor ({near} points)");
    for seed in [3, 4] {
        let out = src.synthesize(0, seed).unwrap();
        for ids in [&out.src.base_ids, &out.tgt.base_ids] {
            assert!(ids.iter().all(|&id| (pts[id as usize] - centre).norm() > 0.4));
        }
    }
}

#[test]
fn tum_preset_on_a_depth_fragment_positives_are_exact() {
    // No TUM cloud is shared; a 3DMatch RGB-D fragment is the closest indoor depth data.
    let Some(data) = shared_data() else { return };
    let file = data.join("3dmatch/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_2.ply");
    let src = source(vec![file], Preset::Tum, METRIC);
    check_source("tum", &src, &[5]);
}

#[test]
fn bunny_scan_positives_are_exact() {
    // An object scan: normalised into the unit sphere, as ModelNet shapes are, with the
    // ModelNet preset.
    let Some(data) = shared_data() else { return };
    let file = data.join("bunny/scans/bun045.ply");
    let options = ScanOptions { normalization: Normalization::UnitSphere, ..METRIC };
    let src = source(vec![file], Preset::ModelNet, options);
    check_source("bunny", &src, &[1, 2, 3]);
}

#[test]
fn pairs_are_deterministic_for_a_seed() {
    let Some(data) = shared_data() else { return };
    let file = data.join("bunny/scans/bun000.ply");
    let options = ScanOptions { normalization: Normalization::UnitSphere, ..METRIC };
    let src = source(vec![file], Preset::ModelNet, options);
    let a = src.pair(0, 42).unwrap();
    let b = src.pair(0, 42).unwrap();
    assert_eq!(a, b);
    let c = src.pair(0, 43).unwrap();
    assert_ne!(a.src, c.src);
    // A fresh source (cold cache) gives the same pair.
    let fresh = source(vec![data.join("bunny/scans/bun000.ply")], Preset::ModelNet, options);
    assert_eq!(fresh.pair(0, 42).unwrap(), a);
}

#[test]
fn nearest_rule_on_a_real_scan() {
    let Some(data) = shared_data() else { return };
    let mut config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    config.pairs.rule = msreg_udge::presets::PositiveRule::Nearest;
    let options = ScanOptions { normalization: Normalization::UnitSphere, ..METRIC };
    let src =
        UnlabelledScans::from_files(vec![data.join("bunny/scans/bun090.ply")], config, options)
            .unwrap();
    let base = src.base(0).unwrap();
    let out = src.synthesize(0, 9).unwrap();
    let noise = src.synthesizer().config().max_augment_displacement_m();
    assert_positives_exact(&out, &base, 0.05, noise, msreg_udge::presets::PositiveRule::Nearest);
    let same = out
        .pair
        .positives
        .iter()
        .filter(|c| out.src.base_ids[c.src as usize] == out.tgt.base_ids[c.tgt as usize])
        .count();
    assert!(same > 0, "the nearest rule never matched a point to itself");
}
