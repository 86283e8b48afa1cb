//! The loaders on the real folders of ../shared/data: pair counts, what is skipped and why,
//! and the ground truth against independently known values.

use msreg_bench::datasets::scans::parse_conf;
use msreg_bench::datasets::{CloudSource, Dataset, LoadOptions, load, load_fragment};
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_io::read_named_poses;
use msreg_tests::shared_data;

#[test]
fn threedmatch_keeps_the_one_pair_with_both_fragments() {
    let Some(data) = shared_data() else { return };
    let list = load(Dataset::ThreeDMatch, &data.join("3dmatch"), &LoadOptions::standard()).unwrap();
    // redkitchen has fragments 0 and 1 only: gt.log pair (0, 1) is the one pair left.
    assert_eq!(list.pairs.len(), 1);
    let p = &list.pairs[0];
    assert_eq!(
        (p.scene.as_str(), p.src.id.as_str(), p.tgt.id.as_str()),
        ("7-scenes-redkitchen", "1", "0")
    );
    assert!(p.consecutive && p.information.is_some());
    // 6 of the 8 scenes have no folder here.
    let missing_scenes = list.skipped.iter().filter(|s| s.item == "scene").count();
    assert_eq!(missing_scenes, 6);
    // Every other redkitchen pair is skipped for a missing fragment.
    let gt =
        msreg_io::gt_log::read_gt_log(&data.join("3dmatch/7-scenes-redkitchen/gt.log")).unwrap();
    let skipped_kitchen = list.skipped.iter().filter(|s| s.scene == "7-scenes-redkitchen").count();
    assert_eq!(skipped_kitchen, gt.len() - 1);
    assert!(list.skipped.iter().all(|s| s.item == "scene" || s.reason.contains("missing")));
    println!("{} pairs, {} skipped", list.pairs.len(), list.skipped.len());
}

#[test]
fn threedlomatch_and_a_single_scene_folder() {
    let Some(data) = shared_data() else { return };
    let lo = load(Dataset::ThreeDLoMatch, &data.join("3dmatch"), &LoadOptions::standard()).unwrap();
    // Fragments 0 and 1 overlap by more than 30 %: not a 3DLoMatch pair.
    assert!(lo.pairs.is_empty());
    assert!(
        lo.skipped.iter().any(|s| s.scene == "7-scenes-redkitchen" && s.reason.contains("missing"))
    );
    // A scene folder given directly is one scene.
    let one = load(
        Dataset::ThreeDMatch,
        &data.join("3dmatch/7-scenes-redkitchen"),
        &LoadOptions::standard(),
    )
    .unwrap();
    assert_eq!(one.pairs.len(), 1);
}

#[test]
fn fontana_sequences_are_listed_and_their_absent_clouds_counted() {
    let Some(data) = shared_data() else { return };
    let root = data.join("fontana");
    let eth = load(Dataset::Eth, &root, &LoadOptions::standard()).unwrap();
    // 8 sequences × 100 problems, no cloud here: all 800 skipped, none lost.
    assert!(eth.pairs.is_empty());
    assert_eq!(eth.skipped.len(), 800);
    let tum = load(Dataset::Tum, &root, &LoadOptions::standard()).unwrap();
    assert_eq!(tum.skipped.len(), 300);
    assert!(tum.skipped.iter().all(|s| s.reason.contains(".pcd missing")));
}

#[test]
fn rgbd_frames_pair_with_the_trajectory_and_the_tum_frame_has_no_pose() {
    let Some(data) = shared_data() else { return };
    let list = load(Dataset::Rgbd, &data.join("rgbd"), &LoadOptions::standard()).unwrap();
    assert_eq!(list.pairs.len(), 2);
    assert!(
        list.skipped.iter().any(|s| s.scene == "tum-frame" && s.reason.contains("no usable poses"))
    );
    let p = &list.pairs[0];
    assert_eq!((p.src.id.as_str(), p.tgt.id.as_str()), ("1", "0"));
    // The camera moves by about 2.4 cm and 0.7° between frames 0 and 1 (trajectory.log).
    let t = p.t_tgt_from_src.translation.vector.norm();
    assert!(t > 0.01 && t < 0.05, "{t}");
    let CloudSource::Depth(frame) = &p.src.source else { panic!("depth source") };
    assert_eq!(frame.depth_units_per_m, 1000.0);
    let cloud = load_fragment(&p.src).unwrap();
    assert!(cloud.len() > 100_000, "{}", cloud.len());
    let z_max = cloud.positions().iter().map(|q| q.z).fold(0.0, f32::max);
    assert!(z_max > 0.5 && z_max < 10.0, "{z_max}");
}

#[test]
fn scans_pair_neighbouring_bunny_views_and_the_car_readings() {
    let Some(data) = shared_data() else { return };
    let bunny = load(Dataset::Scans, &data.join("bunny"), &LoadOptions::standard()).unwrap();
    let ids: Vec<_> = bunny.pairs.iter().map(|p| (p.src.id.as_str(), p.tgt.id.as_str())).collect();
    assert_eq!(
        ids,
        [("bun045.ply", "bun000.ply"), ("bun090.ply", "bun045.ply"), ("bun180.ply", "bun090.ply")]
    );
    let car = load(Dataset::Scans, &data.join("lidar/libpointmatcher"), &LoadOptions::standard())
        .unwrap();
    assert_eq!(car.pairs.len(), 1);
    assert_eq!(car.pairs[0].src.id, "car_cloud401.csv");
    // cloudList.csv names readings but no poses.
    assert!(car.skipped.iter().any(|s| s.item == "cloudList.csv"));
}

/// The `bmesh` lines of the Stanford bunny's `bun.conf` (from the Stanford 3D scanning
/// repository), parsed with [`parse_conf`], give the poses of
/// `poses_world_from_scan.txt`, which were derived from that file.
#[test]
fn stanford_conf_matches_the_derived_pose_file() {
    let Some(data) = shared_data() else { return };
    let conf = "camera 0.0172 -0.0936 -0.734  -0.0461723 0.970603 -0.235889 0.0124573\n\
                bmesh bun000.ply 0 0 0 0 0 0 1\n\
                bmesh bun045.ply -0.0520211 -0.000383981 -0.0109223 0.00548449 -0.294635 -0.0038555 0.955586\n";
    let from_conf = parse_conf(conf, std::path::Path::new("bun.conf")).unwrap();
    let derived = read_named_poses(&data.join("bunny/scans/poses_world_from_scan.txt")).unwrap();
    for (name, pose) in &from_conf {
        let (_, reference) = derived.iter().find(|(n, _)| n == name).unwrap();
        assert!(rotation_error_deg(pose, reference) < 1e-3, "{name}");
        assert!(translation_error_m(pose, reference) < 1e-8, "{name}");
    }
}
