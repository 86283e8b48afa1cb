//! The pair sources on real data: supervised 3DMatch pairs, synthetic pre-training shapes,
//! the loader over a real source, and the preview files.

use std::sync::Arc;

use msreg_geometry::ports::PairSource as _;
use msreg_io::{read_cloud, sample_surface, write_ply};
use msreg_udge::loader::{LoaderConfig, PrefetchLoader};
use msreg_udge::presets::{Preset, UdgeConfig};
use msreg_udge::preview::preview_pairs;
use msreg_udge::sources::{
    ModelNetClasses, ModelNetSplit, ShapeKind, ShapeOptions, SupervisedConfig, SupervisedPairs,
    SyntheticShapes, procedural_shape,
};

use crate::{shared_data, temp_dir};

#[test]
fn supervised_pairs_match_under_the_ground_truth() {
    let Some(data) = shared_data() else { return };
    let scene = data.join("3dmatch/7-scenes-redkitchen");
    let pairs = SupervisedPairs::open(&scene, SupervisedConfig::three_dmatch().unwrap()).unwrap();
    // Only fragments 0 and 1 are shared: the one record naming both survives.
    assert_eq!(pairs.len(), 1);
    assert_eq!(pairs.fragments(0), Some((0, 1)));
    let s = pairs.sample(0, 3).unwrap();
    // The second call is served from the cache of prepared fragments: same pair.
    assert_eq!(pairs.sample(0, 3).unwrap(), s);
    assert_ne!(pairs.sample(0, 4).unwrap().pair.src, s.pair.src);
    assert!(s.overlap > 0.3, "overlap {}", s.overlap);
    assert!(!s.pair.positives.is_empty() && s.pair.positives.len() <= 30_000);
    // Anisotropic scale: no rigid relative pose.
    assert!(s.pair.t_tgt_from_src.is_none());
    let inv_s = s.t_src_from_fragment.try_inverse().unwrap();
    let inv_t = s.t_tgt_from_fragment.try_inverse().unwrap();
    let m = s.t_fragments.to_homogeneous();
    let noise = 3f64.sqrt() * 0.05;
    let mut sum = 0.0;
    for c in &s.pair.positives {
        let p = m * inv_s * s.pair.src.positions()[c.src as usize].cast::<f64>().to_homogeneous();
        let q = inv_t * s.pair.tgt.positions()[c.tgt as usize].cast::<f64>().to_homogeneous();
        let d = (p - q).xyz().norm();
        assert!(d < 0.05 + 2.0 * noise + 1e-3, "{c:?}: {d} m");
        sum += d;
    }
    let mean = sum / s.pair.positives.len() as f64;
    // Noise σ = 5 mm per coordinate on both sides: the mean is far below the bound.
    assert!(mean < 0.04, "mean positive distance {mean}");
    println!(
        "supervised redkitchen 0-1: overlap {:.3}, {} positives, mean {mean:.4} m",
        s.overlap,
        s.pair.positives.len()
    );

    // Without augmentation, the relative pose is the ground truth itself.
    let mut rigid = SupervisedConfig::three_dmatch().unwrap();
    rigid.augment.clear();
    let plain = SupervisedPairs::open(&scene, rigid).unwrap().sample(0, 3).unwrap();
    let t = plain.pair.t_tgt_from_src.unwrap();
    assert!((t.to_homogeneous() - plain.t_fragments.to_homogeneous()).amax() < 1e-9);
    for c in &plain.pair.positives {
        let d = (t.cast::<f32>() * plain.pair.src.positions()[c.src as usize]
            - plain.pair.tgt.positions()[c.tgt as usize])
            .norm();
        assert!(d <= 0.05 + 1e-5);
    }
    // A folder of scenes finds the pairs of every scene with both fragments present.
    let all =
        SupervisedPairs::open(&data.join("3dmatch"), SupervisedConfig::three_dmatch().unwrap())
            .unwrap();
    assert_eq!(all.len(), 1);
}

fn shape_options(procedural: usize, scenes: usize) -> ShapeOptions {
    ShapeOptions {
        points_per_shape: 10_000,
        procedural_shapes: procedural,
        indoor_scenes: scenes,
        cache_shapes: 4,
        shape_seed: 1,
    }
}

#[test]
fn synthetic_shapes_cover_meshes_procedural_shapes_and_scenes() {
    let Some(data) = shared_data() else { return };
    let config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    let shapes = SyntheticShapes::new(config, shape_options(5000, 1000))
        .unwrap()
        .with_mesh_dir(&data.join("meshes/modelnet"))
        .unwrap()
        .with_mesh_dir(&data.join("meshes/cgal"))
        .unwrap();
    assert_eq!(shapes.len(), 14 + 43 + 5000 + 1000);
    for index in [0, 20, 14 + 43, 14 + 43 + 4999, 14 + 43 + 5000, shapes.len() - 1] {
        let kind = shapes.kind(index).unwrap();
        let cloud = shapes.shape(index).unwrap();
        assert_eq!(cloud.len(), 10_000, "{kind:?}");
        assert!(cloud.normals().is_some(), "{kind:?}");
        let c = cloud.centroid().unwrap();
        assert!(c.coords.norm() < 1e-4, "{kind:?}: centroid {c}");
        let r = cloud.positions().iter().map(|p| p.coords.norm()).fold(0.0f32, f32::max);
        assert!((r - 1.0).abs() < 1e-4, "{kind:?}: radius {r}");
        assert_eq!(shapes.shape(index).unwrap(), cloud, "{kind:?}: not deterministic");
        let pair = shapes.synthesize(index, 7).unwrap();
        assert!(!pair.pair.positives.is_empty(), "{kind:?}");
    }
    assert!(matches!(shapes.kind(14 + 43).unwrap(), ShapeKind::Procedural(0)));
    assert!(matches!(shapes.kind(shapes.len() - 1).unwrap(), ShapeKind::Scene(999)));
    assert!(shapes.kind(shapes.len()).is_err());
    // Distinct procedural shapes.
    assert_ne!(shapes.shape(14 + 43).unwrap(), shapes.shape(14 + 44).unwrap());
}

#[test]
fn modelnet_resampled_folders_are_read_by_split() {
    // A miniature `modelnet40_normal_resampled`: two classes, txt `x,y,z,nx,ny,nz`.
    let root = temp_dir("modelnet");
    let mut train = String::new();
    for (class, seed) in [("night_stand", 1u64), ("chair", 2)] {
        std::fs::create_dir_all(root.join(class)).unwrap();
        let cloud = sample_surface(&procedural_shape(seed).unwrap(), 10_000, seed).unwrap();
        let mut text = String::new();
        for (p, n) in cloud.positions().iter().zip(cloud.normals().unwrap()) {
            text.push_str(&format!("{},{},{},{},{},{}\n", p.x, p.y, p.z, n.x, n.y, n.z));
        }
        let name = format!("{class}_0001");
        std::fs::write(root.join(class).join(format!("{name}.txt")), text).unwrap();
        train.push_str(&name);
        train.push('\n');
    }
    std::fs::write(root.join("modelnet10_train.txt"), &train).unwrap();
    let config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    let split = ModelNetSplit { classes: ModelNetClasses::Ten, train: true };
    let shapes = SyntheticShapes::new(config.clone(), shape_options(0, 0))
        .unwrap()
        .with_modelnet(&root, split)
        .unwrap();
    assert_eq!(shapes.len(), 2);
    let first = shapes.shape(0).unwrap();
    assert_eq!(first.len(), 10_000);
    assert!(first.normals().is_some());
    assert!(shapes.pair(1, 3).is_ok());
    let test_split = ModelNetSplit { classes: ModelNetClasses::Ten, train: false };
    assert!(
        SyntheticShapes::new(config.clone(), shape_options(0, 0))
            .unwrap()
            .with_modelnet(&root, test_split)
            .is_err()
    );
    std::fs::write(root.join("modelnet10_train.txt"), "sofa_0001\n").unwrap();
    assert!(
        SyntheticShapes::new(config, shape_options(0, 0))
            .unwrap()
            .with_modelnet(&root, split)
            .is_err()
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn loader_streams_a_real_source_deterministically() {
    let config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    let shapes = Arc::new(
        SyntheticShapes::new(
            config,
            ShapeOptions { points_per_shape: 4000, ..shape_options(6, 0) },
        )
        .unwrap(),
    );
    let loader_config = LoaderConfig { batch_size: 4, prefetch_batches: 1, epochs: 1, seed: 5 };
    let run = || -> Vec<_> {
        PrefetchLoader::new(Arc::clone(&shapes), loader_config)
            .unwrap()
            .map(|b| b.unwrap())
            .collect()
    };
    let a = run();
    assert_eq!(a.iter().map(|b| b.pairs.len()).collect::<Vec<_>>(), vec![4, 2]);
    assert_eq!(a, run());
    // Each batch holds exactly the pairs the source gives for the loader's seed.
    let seed = PrefetchLoader::pair_seed(5, 0);
    for b in &a {
        for (i, p) in b.indices.iter().zip(&b.pairs) {
            assert_eq!(&shapes.pair(*i, seed).unwrap(), p);
        }
    }
}

#[test]
fn preview_writes_coloured_pairs() {
    let Some(data) = shared_data() else { return };
    let config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    let shapes = SyntheticShapes::new(config, shape_options(0, 0))
        .unwrap()
        .with_mesh_dir(&data.join("meshes/modelnet"))
        .unwrap();
    let out = temp_dir("preview");
    let paths = preview_pairs(&shapes, 2, 11, &out).unwrap();
    assert_eq!(paths.len(), 4);
    for (k, pair_paths) in paths.chunks(2).enumerate() {
        let pair = shapes.pair(k, 11).unwrap();
        let src = read_cloud(&pair_paths[0]).unwrap();
        let tgt = read_cloud(&pair_paths[1]).unwrap();
        assert_eq!(src.len(), pair.src.len());
        assert_eq!(tgt.len(), pair.tgt.len());
        let grey = [150u8, 150, 150];
        let coloured = src.colors().unwrap().iter().filter(|c| **c != grey).count();
        let distinct_src: std::collections::HashSet<u32> =
            pair.positives.iter().map(|c| c.src).collect();
        assert_eq!(coloured, distinct_src.len());
        // The two ends of a positive share a colour.
        let c = pair.positives.last().unwrap();
        assert_eq!(src.colors().unwrap()[c.src as usize], tgt.colors().unwrap()[c.tgt as usize]);
    }
    write_ply(&out.join("x.ply"), &read_cloud(&paths[0]).unwrap()).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}
