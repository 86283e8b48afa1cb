//! Every committed configuration file under `configs/udge/` loads from disk and validates,
//! and matches the preset compiled into the crate (or, for the `--pairs-config` files, the
//! preset they are derived from).

use std::path::Path;

use msreg_udge::param::Scalar;
use msreg_udge::presets::{Preset, TransformSpec, UdgeConfig};
use msreg_udge::sources::SupervisedConfig;

#[test]
fn every_config_file_loads() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/udge"));
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "3dmatch",
            "3dmatch-supervised",
            "eth",
            "general-indoor",
            "modelnet",
            "tum",
            "turntable",
            "turntable-fine",
            "turntable-fine-views"
        ]
    );
    for name in &names {
        let path = dir.join(format!("{name}.toml"));
        if name == "turntable" {
            assert_turntable_is_modelnet_turning_about_y(UdgeConfig::load(&path).unwrap());
        } else if name == "turntable-fine" {
            let turntable = UdgeConfig::load(&dir.join("turntable.toml")).unwrap();
            assert_fine_is_turntable_at_a_finer_grid(UdgeConfig::load(&path).unwrap(), turntable);
        } else if name == "turntable-fine-views" {
            let fine = UdgeConfig::load(&dir.join("turntable-fine.toml")).unwrap();
            assert_views_is_fine_behind_a_turned_scanner(UdgeConfig::load(&path).unwrap(), fine);
        } else if name == "general-indoor" {
            assert_general_is_3dmatch_with_density_and_full_turns(UdgeConfig::load(&path).unwrap());
        } else if let Some(preset) = Preset::from_name(name) {
            let loaded = UdgeConfig::load(&path).unwrap();
            assert_eq!(loaded, UdgeConfig::preset(preset).unwrap(), "{name}");
            assert_eq!(loaded.name, *name);
        } else {
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(
                SupervisedConfig::from_toml(&text, name).unwrap(),
                SupervisedConfig::three_dmatch().unwrap()
            );
        }
    }
}

/// The general model's pairs are the 3DMatch preset with a density lottery put before the
/// rotation (two of its four draws thin, two leave the cloud as it is) and full turns.
fn assert_general_is_3dmatch_with_density_and_full_turns(mut general: UdgeConfig) {
    assert_eq!(general.name, "general-indoor");
    let at =
        general.augment.iter().position(|s| matches!(s, TransformSpec::Lottery { .. })).unwrap();
    let TransformSpec::Lottery { options } = general.augment.remove(at) else { unreachable!() };
    let thinning: Vec<bool> = options
        .iter()
        .map(|o| match o {
            TransformSpec::PeriodicSampling { prop, .. } => *prop != Scalar::Fixed(1.0),
            other => panic!("the lottery holds periodic sampling only, got {other:?}"),
        })
        .collect();
    assert_eq!(thinning, [true, true, false, false]);
    match &mut general.augment[at] {
        TransformSpec::RandomRotation { max_angle_deg } => {
            assert_eq!(*max_angle_deg, [360.0; 3]);
            *max_angle_deg = [180.0; 3];
        }
        other => panic!("the rotation follows the lottery, got {other:?}"),
    }
    general.name = "3dmatch".into();
    assert_eq!(general, UdgeConfig::preset(Preset::ThreeDMatch).unwrap(), "nothing else differs");
}

/// The turntable pairs are the ModelNet preset with the augmentation's rotation narrowed to
/// the vertical axis, and nothing else changed.
fn assert_turntable_is_modelnet_turning_about_y(mut turntable: UdgeConfig) {
    assert_eq!(turntable.name, "turntable");
    let rotation = turntable
        .augment
        .iter_mut()
        .find_map(|s| match s {
            TransformSpec::RandomRotation { max_angle_deg } => Some(max_angle_deg),
            _ => None,
        })
        .unwrap();
    assert_eq!(*rotation, [10.0, 180.0, 10.0]);
    *rotation = [180.0; 3];
    turntable.name = "modelnet".into();
    assert_eq!(turntable, UdgeConfig::preset(Preset::ModelNet).unwrap());
}

/// The views file is the fine turntable file with one step put first: each side re-sampled
/// by a scanner turned about y from the Stanford scans' z, at 1.5 times the pre-grid.
fn assert_views_is_fine_behind_a_turned_scanner(mut views: UdgeConfig, fine: UdgeConfig) {
    assert_eq!(views.name, "turntable-fine-views");
    let first = views.augment.remove(0);
    let pre_grid_m = f64::from(fine.pre_grid.unwrap().voxel_m);
    match first {
        TransformSpec::VirtualView { toward_sensor, max_turn_deg, pixel_m: Scalar::Fixed(p) } => {
            assert_eq!(toward_sensor, [0.0, 0.0, 1.0]);
            assert_eq!(max_turn_deg, [0.0, 60.0, 0.0]);
            assert!((p - 1.5 * pre_grid_m).abs() < 1e-9, "pixel {p}");
        }
        other => panic!("expected a fixed-pixel virtual_view first, got {other:?}"),
    }
    views.name = fine.name.clone();
    assert_eq!(views, fine);
}

/// The fine turntable pairs are the turntable ones with every sampling and matching length
/// scaled by 0.4 (the grid's ratio, 0.016 against 0.04) and 1 / 0.4² the points per cloud;
/// crops, rotations and scaling unchanged.
fn assert_fine_is_turntable_at_a_finer_grid(mut fine: UdgeConfig, turntable: UdgeConfig) {
    const RATIO: f64 = 0.4;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6 * b.abs().max(1e-3);
    assert_eq!(fine.name, "turntable-fine");
    let (grid, grid0) = (fine.pre_grid.as_mut().unwrap(), turntable.pre_grid.unwrap());
    assert!(close(f64::from(grid.voxel_m), RATIO * f64::from(grid0.voxel_m)), "{grid:?}");
    grid.voxel_m = grid0.voxel_m;
    let overlap0 = f64::from(turntable.pairs.max_dist_overlap_m);
    assert!(close(f64::from(fine.pairs.max_dist_overlap_m), RATIO * overlap0));
    fine.pairs.max_dist_overlap_m = turntable.pairs.max_dist_overlap_m;
    assert_eq!(fine.augment.len(), turntable.augment.len());
    for (spec, spec0) in fine.augment.iter_mut().zip(&turntable.augment) {
        match (spec, spec0) {
            (TransformSpec::FixedPoints { n }, TransformSpec::FixedPoints { n: n0 }) => {
                assert_eq!(*n as f64, (*n0 as f64 / (RATIO * RATIO)).round());
                *n = *n0;
            }
            (
                TransformSpec::RandomNoise { sigma_m, clip_m },
                TransformSpec::RandomNoise { sigma_m: s0, clip_m: c0 },
            ) => {
                assert!(close(*sigma_m, RATIO * s0) && close(*clip_m, RATIO * c0));
                (*sigma_m, *clip_m) = (*s0, *c0);
            }
            (
                TransformSpec::GridSampling { voxel_m, .. },
                TransformSpec::GridSampling { voxel_m: v0, .. },
            ) => {
                assert!(close(f64::from(*voxel_m), RATIO * f64::from(*v0)));
                *voxel_m = *v0;
            }
            _ => {}
        }
    }
    fine.name = turntable.name.clone();
    assert_eq!(fine, turntable, "nothing else differs");
}
