//! Shapes, parameter counts, weight sharing and gradient flow.
#![allow(
    clippy::unwrap_used,
    clippy::print_stderr,
    reason = "tests: a panic is a failure, and the measured figures are printed"
)]

mod common;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use common::{moved_copy_pair, room_scan, tiny_config};
use msreg_model::loss::{ContrastiveConfig, hardest_contrastive};
use msreg_model::params::{count_parameters, trainable_vars};
use msreg_model::{ModelConfig, MsSvConv};
use rand::SeedableRng as _;

fn build(config: &ModelConfig) -> (VarMap, MsSvConv) {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = MsSvConv::new(config, vb).unwrap();
    (varmap, model)
}

#[test]
fn paper_parameter_counts() {
    let shared3 = ModelConfig::paper(0.02, 3);
    assert_eq!(count_parameters(&build(&shared3).0), 9_137_152);
    let unshared3 = ModelConfig { shared_weights: false, ..shared3.clone() };
    assert_eq!(count_parameters(&build(&unshared3).0), 27_403_008);
    assert_eq!(count_parameters(&build(&ModelConfig::paper(0.02, 1)).0), 9_135_104);
}

#[test]
fn every_shipped_config_builds_and_counts() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/model");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let config = ModelConfig::from_toml_file(&path).unwrap();
        let n = count_parameters(&build(&config).0);
        // The U-Net is most of the model; a 1.0-width model is the paper's network.
        if config.width == 1.0 && config.shared_weights {
            let heads = config.num_heads();
            let fc = heads * 32 * 32 + 64 + 32 * 32 + 64;
            assert_eq!(n, 9_130_784 + 2_144 + fc, "{}", path.display());
        }
        assert!(n > 0);
        seen += 1;
    }
    assert!(seen >= 3, "configs/model holds {seen} configurations");
}

#[test]
fn shared_heads_hold_one_set_of_weights() {
    let shared = ModelConfig::paper(0.02, 3);
    let (varmap, _) = build(&ModelConfig { width: 0.125, ..shared.clone() });
    let names: Vec<String> = trainable_vars(&varmap).into_iter().map(|(n, _)| n).collect();
    assert!(
        names.iter().all(|n| n.starts_with("heads.0.") || n.starts_with("fusion.")),
        "{names:?}"
    );
    let (unshared, _) = build(&ModelConfig { width: 0.125, shared_weights: false, ..shared });
    let per_head = |h: usize| {
        trainable_vars(&unshared)
            .iter()
            .filter(|(n, _)| n.starts_with(&format!("heads.{h}.")))
            .count()
    };
    assert_eq!((per_head(0), per_head(1), per_head(2)), (per_head(0), per_head(0), per_head(0)));
    assert_eq!(per_head(0), names.iter().filter(|n| n.starts_with("heads.0.")).count());
}

#[test]
fn descriptors_are_unit_rows_one_per_point() {
    let (_, model) = build(&tiny_config());
    let a = room_scan(0.05);
    let b = room_scan(0.1);
    let f = model.forward_t(&[a.positions(), b.positions()], true).unwrap();
    assert_eq!(f.dims(), &[a.len() + b.len(), 32]);
    let norms = f.sqr().unwrap().sum(1).unwrap().sqrt().unwrap().to_vec1::<f32>().unwrap();
    assert!(norms.iter().all(|n| (n - 1.0).abs() < 1e-4), "{:?}", &norms[..4]);
    let eval = model.forward_t(&[a.positions()], false).unwrap();
    assert_eq!(eval.dims(), &[a.len(), 32]);
}

#[test]
fn gradient_reaches_every_parameter() {
    for shared_weights in [true, false] {
        let config = ModelConfig { shared_weights, ..tiny_config() };
        let (varmap, model) = build(&config);
        let pair = moved_copy_pair(&room_scan(0.06));
        let f0 = model.forward_t(&[pair.src.positions()], true).unwrap();
        let f1 = model.forward_t(&[pair.tgt.positions()], true).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let loss =
            hardest_contrastive(&f0, &f1, &pair.positives, &ContrastiveConfig::default(), &mut rng)
                .unwrap();
        let grads = loss.total.backward().unwrap();
        for (name, var) in trainable_vars(&varmap) {
            let g = grads.get(var.as_tensor()).unwrap_or_else(|| panic!("{name} has no gradient"));
            let norm = g.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(norm > 0.0 && norm.is_finite(), "{name}: |grad|² = {norm}");
        }
    }
}

#[test]
fn shifting_by_whole_cells_of_every_grid_keeps_the_descriptors() {
    // Equivariance: a shift by whole cells of every head's coarsest level (grid · 8) leaves
    // every voxelisation and kernel map identical up to translation, so descriptors agree.
    let (_, model) = build(&tiny_config());
    let cloud = common::shape_cloud(1, 0.1);
    let cell = 0.16 * 8.0;
    let shift = nalgebra::Vector3::new(cell, -2.0 * cell, 3.0 * cell);
    let moved: Vec<_> = cloud.positions().iter().map(|p| p + shift.cast::<f32>()).collect();
    let both = model.forward_t(&[cloud.positions(), &moved], true).unwrap();
    let n = cloud.len();
    let a = both.narrow(0, 0, n).unwrap();
    let b = both.narrow(0, n, n).unwrap();
    let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    assert!(diff < 1e-4, "max |Δ| = {diff}");
}
