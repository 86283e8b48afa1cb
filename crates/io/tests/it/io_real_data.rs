//! Every cloud, mesh and pose file under `shared/data` loads, with the point counts its
//! header (or line count) declares.

use std::collections::BTreeSet;
use std::path::Path;
use std::time::Instant;

use msreg_geometry::transform::rotation_error_deg;
use msreg_io::{
    TriangleMesh, read_cloud, read_cloud_with_report, read_mesh, read_named_poses,
    read_pose_list_csv, read_transform, sample_surface, write_ply,
};

use msreg_tests::shared_data;

/// Organized depth-sensor clouds (640 × 480, PCD `binary_compressed`) whose invalid pixels
/// are NaN: path under `shared/data`, points the header declares, points a reader drops.
const ORGANIZED: &[(&str, usize, usize)] = &[
    ("kinect/grabber_sequence/frame_20121214T142255.814212.pcd", 307_200, 35_625),
    ("kinect/grabber_sequence/frame_20121214T142256.068683.pcd", 307_200, 35_805),
    ("kinect/grabber_sequence/frame_20121214T142256.332395.pcd", 307_200, 35_872),
    ("kinect/milk_cartoon_all_small_clorox.pcd", 307_200, 65_793),
    ("kinect/office1.pcd", 307_200, 52_744),
    ("kinect/table_scene_mug_stereo_textured.pcd", 307_200, 97_920),
];

/// Point clouds: path under `shared/data`, points its header (or line count) declares.
const CLOUDS: &[(&str, usize)] = &[
    ("3dmatch/7-scenes-redkitchen/cloud_bin_0.ply", 258342),
    ("3dmatch/7-scenes-redkitchen/cloud_bin_1.ply", 268977),
    ("3dmatch/moved-pair/cloud_bin_0_moved.ply", 258342),
    ("3dmatch/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_2.ply", 347060),
    ("3dmatch/voxelized-pair/ref.ply", 18977),
    ("3dmatch/voxelized-pair/src.ply", 15953),
    ("bunny/scans/bun000.ply", 40256),
    ("bunny/scans/bun045.ply", 40097),
    ("bunny/scans/bun090.ply", 30379),
    ("bunny/scans/bun180.ply", 40251),
    ("eth/gazebo_summer/eth_gazebo_summer_Hokuyo_10.ply", 109672),
    ("eth/gazebo_summer/eth_gazebo_summer_Hokuyo_12.ply", 87944),
    ("lidar/libpointmatcher/car_cloud400.csv", 24989),
    ("lidar/libpointmatcher/car_cloud401.csv", 25193),
    ("lidar/libpointmatcher/cloud.00000.vtk", 24989),
    ("lidar/libpointmatcher/cloud.00001.vtk", 25193),
    ("lidar/libpointmatcher/cloud.00002.vtk", 24154),
    ("pcd/bun0.pcd", 397),
    ("pcd/bun01.pcd", 200),
    ("pcd/bun02.pcd", 217),
    ("pcd/bun03.pcd", 197),
    ("pcd/bun4.pcd", 361),
    ("pcd/bunny.pcd", 397),
    ("pcd/car6.pcd", 10031),
    ("pcd/o3d_feature_cloud_bin_0.pcd", 3903),
    ("pcd/o3d_feature_cloud_bin_1.pcd", 3458),
    ("solver/teaser/benchmark_1/dst.ply", 10),
    ("solver/teaser/benchmark_1/src.ply", 10),
    ("solver/teaser/benchmark_2/dst.ply", 10),
    ("solver/teaser/benchmark_2/src.ply", 10),
    ("solver/teaser/benchmark_3/dst.ply", 10),
    ("solver/teaser/benchmark_3/src.ply", 10),
    ("solver/teaser/benchmark_4/dst.ply", 50),
    ("solver/teaser/benchmark_4/src.ply", 50),
    ("solver/teaser/benchmark_5/dst.ply", 100),
    ("solver/teaser/benchmark_5/src.ply", 100),
    ("solver/teaser/benchmark_6/dst.ply", 100),
    ("solver/teaser/benchmark_6/src.ply", 100),
];

const MESHES: &[(&str, usize, usize)] = &[
    ("meshes/cgal/ALSTOM_TEST4.off", 1138, 2033),
    ("meshes/cgal/ChineseDragon-10kv.off", 10000, 19994),
    ("meshes/cgal/anchor.off", 519, 1050),
    ("meshes/cgal/armadillo.off", 26002, 52000),
    ("meshes/cgal/b9_mesh.off", 5951, 10174),
    ("meshes/cgal/bear.off", 13826, 27648),
    ("meshes/cgal/blade.off", 8231, 16222),
    ("meshes/cgal/boeing.off", 2741, 2564),
    ("meshes/cgal/bones.off", 2154, 4204),
    ("meshes/cgal/bull.off", 6200, 12396),
    ("meshes/cgal/bunny00.off", 37706, 75408),
    ("meshes/cgal/cactus.off", 620, 1236),
    ("meshes/cgal/camel.off", 9770, 19536),
    ("meshes/cgal/cheese.off", 8629, 17786),
    ("meshes/cgal/couplingdown.off", 1841, 3714),
    ("meshes/cgal/cow.off", 2904, 5804),
    ("meshes/cgal/dino.off", 3916, 7828),
    ("meshes/cgal/diplodocus.off", 23982, 47960),
    ("meshes/cgal/elephant.off", 2775, 5558),
    ("meshes/cgal/elk.off", 1645, 3290),
    ("meshes/cgal/fandisk.off", 6475, 12946),
    ("meshes/cgal/femur.off", 3897, 7798),
    ("meshes/cgal/hand.off", 1197, 2390),
    ("meshes/cgal/handle.off", 1165, 2326),
    ("meshes/cgal/head.off", 1487, 2918),
    ("meshes/cgal/helmet.off", 496, 1000),
    ("meshes/cgal/homer.off", 4930, 9856),
    ("meshes/cgal/knot1.off", 3200, 6400),
    ("meshes/cgal/knot2.off", 5760, 11520),
    ("meshes/cgal/lion-head.off", 8356, 16674),
    ("meshes/cgal/lion.off", 7529, 14859),
    ("meshes/cgal/man.off", 17495, 34986),
    ("meshes/cgal/mannequin-devil.off", 12977, 25888),
    ("meshes/cgal/mech-holes-shark.off", 5246, 10192),
    ("meshes/cgal/mushroom.off", 2337, 4608),
    ("meshes/cgal/pig.off", 468, 891),
    ("meshes/cgal/pinion.off", 650, 1300),
    ("meshes/cgal/plane.off", 841, 1600),
    ("meshes/cgal/retinal.off", 3643, 7282),
    ("meshes/cgal/rotor.off", 600, 1200),
    ("meshes/cgal/spool.off", 649, 1294),
    ("meshes/cgal/triceratops.off", 2832, 5660),
    ("meshes/cgal/turbine.off", 9210, 18460),
    ("meshes/misc/bun_zipper_res2.ply", 8171, 16301),
    ("meshes/misc/bun_zipper_res3.ply", 1889, 3851),
    ("meshes/misc/bunny.obj", 1839, 3674),
    ("meshes/misc/dragon_vrip_res3.ply.gz", 22998, 47794),
    ("meshes/misc/dragon_vrip_res4.ply.gz", 5205, 11102),
    ("meshes/misc/teapot.obj", 792, 992),
    ("meshes/modelnet/airplane_0001.off", 27817, 54303),
    ("meshes/modelnet/airplane_0002.off", 23322, 64290),
    ("meshes/modelnet/airplane_0003.off", 19616, 44171),
    ("meshes/modelnet/airplane_0004.off", 16092, 35779),
    ("meshes/modelnet/airplane_0005.off", 14370, 35219),
    ("meshes/modelnet/airplane_0006.off", 13091, 29589),
    ("meshes/modelnet/bathtub_0001.off", 3514, 3546),
    ("meshes/modelnet/bathtub_0002.off", 700, 664),
    ("meshes/modelnet/bathtub_0003.off", 14963, 19985),
    ("meshes/modelnet/bathtub_0004.off", 2842, 3519),
    ("meshes/modelnet/bathtub_0005.off", 18472, 30734),
    ("meshes/modelnet/bed_0001.off", 2095, 1807),
    ("meshes/modelnet/bed_0002.off", 22627, 35299),
    ("meshes/modelnet/bed_0003.off", 2644, 2440),
];

/// Whether `rel` is a file that should appear in one of the tables above.
fn is_cloud_or_mesh(rel: &str) -> bool {
    let name = rel.rsplit('/').next().unwrap_or(rel);
    [".ply", ".ply.gz", ".pcd", ".vtk", ".off", ".obj"].iter().any(|ext| name.ends_with(ext))
        || (name.starts_with("car_cloud") && name.ends_with(".csv"))
}

fn walk(dir: &Path, root: &Path, out: &mut BTreeSet<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            walk(&path, root, out);
        } else {
            let rel = path.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
            if is_cloud_or_mesh(&rel) {
                out.insert(rel);
            }
        }
    }
}

#[test]
fn the_tables_cover_every_cloud_and_mesh_file() {
    let Some(data) = shared_data() else { return };
    let mut found = BTreeSet::new();
    walk(&data, &data, &mut found);
    let listed: BTreeSet<String> = CLOUDS
        .iter()
        .map(|(p, _)| (*p).to_owned())
        .chain(ORGANIZED.iter().map(|(p, _, _)| (*p).to_owned()))
        .chain(MESHES.iter().map(|(p, _, _)| (*p).to_owned()))
        .collect();
    assert_eq!(found, listed);
}

#[test]
fn organized_clouds_drop_exactly_their_invalid_pixels() {
    let Some(data) = shared_data() else { return };
    for &(rel, declared, invalid) in ORGANIZED {
        let (cloud, report) =
            read_cloud_with_report(&data.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
        assert_eq!(cloud.len() + report.dropped_non_finite, declared, "{rel}");
        assert_eq!(report.dropped_non_finite, invalid, "{rel}");
        assert!(cloud.positions().iter().all(|p| p.iter().all(|v| v.is_finite())), "{rel}");
        // A Kinect sees 0.5 to ~10 m in front of it (the sensor frame looks along +z).
        let z_ok = cloud.positions().iter().filter(|p| p.z > 0.3 && p.z < 12.0).count();
        assert!(z_ok * 100 >= cloud.len() * 99, "{rel}: {z_ok} of {} in front", cloud.len());
    }
}

#[test]
fn every_cloud_loads_with_its_declared_point_count() {
    let Some(data) = shared_data() else { return };
    println!("{:<68} {:>8} {:>8}", "cloud", "points", "dropped");
    for &(rel, expected) in CLOUDS {
        let (cloud, report) =
            read_cloud_with_report(&data.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
        println!("{rel:<68} {:>8} {:>8}", cloud.len(), report.dropped_non_finite);
        assert_eq!(cloud.len() + report.dropped_non_finite, expected, "{rel}");
        assert_eq!(report.dropped_non_finite, 0, "{rel}");
        assert!(cloud.positions().iter().all(|p| p.iter().all(|v| v.is_finite())), "{rel}");
    }
}

#[test]
fn attributes_are_found_where_the_files_have_them() {
    let Some(data) = shared_data() else { return };
    let with_normals = [
        "pcd/bun0.pcd",
        "pcd/o3d_feature_cloud_bin_0.pcd",
        "lidar/libpointmatcher/car_cloud400.csv",
    ];
    for rel in with_normals {
        let cloud = read_cloud(&data.join(rel)).unwrap();
        let normals = cloud.normals().unwrap_or_else(|| panic!("{rel}: no normals"));
        let unit = normals.iter().filter(|n| (n.norm() - 1.0).abs() < 1e-3).count();
        assert!(unit * 10 >= normals.len() * 9, "{rel}: {unit} of {} unit", normals.len());
    }
    let o3d = read_cloud(&data.join("pcd/o3d_feature_cloud_bin_0.pcd")).unwrap();
    let colors = o3d.colors().unwrap();
    assert!(colors.iter().any(|c| c != &colors[0]), "colours are all equal");
    let coff = read_cloud(&data.join("meshes/cgal/cactus.off")).unwrap();
    assert_eq!(coff.colors().unwrap()[0], [192, 192, 192]);
    assert!(read_cloud(&data.join("meshes/cgal/cow.off")).unwrap().colors().is_none());
}

#[test]
fn every_mesh_loads_and_samples_within_its_bounds() {
    let Some(data) = shared_data() else { return };
    println!("{:<48} {:>8} {:>9}", "mesh", "vertices", "triangles");
    for &(rel, vertices, triangles) in MESHES {
        let path = data.join(rel);
        let mesh: TriangleMesh = read_mesh(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        println!("{rel:<48} {:>8} {:>9}", mesh.vertices().len(), mesh.triangles().len());
        assert_eq!(mesh.vertices().len(), vertices, "{rel}");
        assert_eq!(mesh.triangles().len(), triangles, "{rel}");
        assert_eq!(read_cloud(&path).unwrap().len(), vertices, "{rel}");
        let samples = sample_surface(&mesh, 10_000, 42).unwrap_or_else(|e| panic!("{rel}: {e}"));
        assert_eq!(samples.len(), 10_000, "{rel}");
        let (lo, hi) = mesh.bounding_box().unwrap();
        for p in samples.positions() {
            assert!(
                (0..3).all(|k| lo[k] <= p[k] && p[k] <= hi[k]),
                "{rel}: sample {p:?} outside [{lo:?}, {hi:?}]"
            );
        }
    }
}

#[test]
fn real_clouds_round_trip_through_write_ply() {
    let Some(data) = shared_data() else { return };
    let dir = std::env::temp_dir().join(format!("msreg-it-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for rel in [
        "pcd/o3d_feature_cloud_bin_1.pcd",
        "3dmatch/voxelized-pair/src.ply",
        "meshes/cgal/dino.off",
    ] {
        let cloud = read_cloud(&data.join(rel)).unwrap();
        let out = dir.join("out.ply");
        write_ply(&out, &cloud).unwrap();
        assert_eq!(read_cloud(&out).unwrap(), cloud, "{rel}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn pose_files_load() {
    let Some(data) = shared_data() else { return };
    let poses = read_named_poses(&data.join("bunny/scans/poses_world_from_scan.txt")).unwrap();
    let names: Vec<&str> = poses.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply"]);
    // bun045's registered pose turns it by 34.3° from bun000 (the nominal 45° of the scan
    // name is the turntable setting; `acos((tr R − 1) / 2)` of the file's matrix).
    let deg = rotation_error_deg(&poses[1].1, &poses[0].1);
    assert!((deg - 34.28).abs() < 0.05, "{deg}");
    let list = read_pose_list_csv(&data.join("lidar/libpointmatcher/carCloudList.csv")).unwrap();
    assert_eq!(list.len(), 2);
    assert_eq!(list[1].0, "car_cloud401.csv");
    assert!((list[1].1.translation.vector.x - 0.0614127).abs() < 1e-9);
    for rel in
        ["3dmatch/moved-pair/T_moved0_from_bin1.txt", "3dmatch/voxelized-pair/T_ref_from_src.txt"]
    {
        read_transform(&data.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    }
    let icp = data.join("lidar/libpointmatcher/icp_data");
    let mut n = 0;
    for entry in std::fs::read_dir(&icp).unwrap() {
        let path = entry.unwrap().path();
        let result = read_transform(&path);
        if path.to_string_lossy().contains("Similarity") {
            // A similarity (scaled) transform is not rigid, and must be refused as such.
            let e = result.unwrap_err().to_string();
            assert!(e.contains("not a rigid transform"), "{e}");
        } else {
            result.unwrap_or_else(|e| panic!("{e}"));
        }
        n += 1;
    }
    assert!(n >= 20, "{n} ref_trans files");
}

#[test]
fn a_large_binary_ply_loads_quickly() {
    let Some(data) = shared_data() else { return };
    let path = data.join("3dmatch/7-scenes-redkitchen/cloud_bin_0.ply");
    let start = Instant::now();
    let cloud = read_cloud(&path).unwrap();
    let ms = start.elapsed().as_secs_f64() * 1e3;
    println!("{}: {} points in {ms:.1} ms", path.display(), cloud.len());
    assert_eq!(cloud.len(), 258_342);
    // A generous guard against an accidental quadratic path, not a benchmark.
    assert!(ms < 2000.0, "{ms} ms");
}

#[test]
fn binary_compressed_pcd_matches_an_independent_lzf_decoder() {
    let Some(data) = shared_data() else { return };
    let cloud = read_cloud(&data.join("pcd/car6.pcd")).unwrap();
    // Values decoded from the same file by a separate, by-the-spec LZF implementation
    // (Python, written while checking the `lzf` crate), field-major layout.
    let p = cloud.positions();
    assert_eq!(p[0].coords.as_slice(), &[-36.64f32, -61.93, -6.34]);
    assert_eq!(p[1234].coords.as_slice(), &[-37.38f32, -62.78, -6.63]);
    assert_eq!(p[10_030].coords.as_slice(), &[-39.51f32, -65.47, -6.95]);
    let (lo, hi) = cloud.bounding_box().unwrap();
    assert_eq!(lo.coords.as_slice(), &[-40.169f32, -68.56, -6.99]);
    assert_eq!(hi.coords.as_slice(), &[-33.95f32, -61.88, -5.43]);
}
