//! Every committed configuration file under `configs/udge/` loads from disk and validates,
//! and matches the preset compiled into the crate (or, for the `--pairs-config` files, the
//! preset they are derived from).

use std::path::Path;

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
    assert_eq!(names, ["3dmatch", "3dmatch-supervised", "eth", "modelnet", "tum", "turntable"]);
    for name in &names {
        let path = dir.join(format!("{name}.toml"));
        if name == "turntable" {
            assert_turntable_is_modelnet_turning_about_y(UdgeConfig::load(&path).unwrap());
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
