//! Every committed configuration file under `configs/udge/` loads from disk and validates,
//! and matches the preset compiled into the crate.

use std::path::Path;

use msreg_udge::presets::{Preset, UdgeConfig};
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
    assert_eq!(names, ["3dmatch", "3dmatch-supervised", "eth", "modelnet", "tum"]);
    for name in &names {
        let path = dir.join(format!("{name}.toml"));
        if let Some(preset) = Preset::from_name(name) {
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
