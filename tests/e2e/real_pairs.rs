use std::path::Path;

use msreg::{Evaluation, PipelineConfig, auto_base_voxel, classical, evaluate};
use msreg_geometry::PointCloud;
use msreg_io::gt_log::read_gt_log;
use msreg_io::{read_cloud, read_named_poses, read_transform};
use msreg_tests::shared_data;
use nalgebra::Isometry3;

/// Registers `src` onto `tgt` at `base_voxel_m` and returns the errors against `gt`.
fn register(
    src: &PointCloud,
    tgt: &PointCloud,
    gt: &Isometry3<f64>,
    base_voxel_m: f32,
) -> Evaluation {
    let config = PipelineConfig::for_base_voxel(base_voxel_m, 0);
    let outcome = classical(&config).unwrap().run(src, tgt, &config).unwrap();
    assert!(outcome.valid, "the estimator found no valid transform");
    let eval = evaluate(&outcome, gt, config.inlier_distance_m());
    println!(
        "{eval:?}, {} correspondences, {} inliers",
        outcome.matches.len(),
        outcome.estimate.inliers.len()
    );
    eval
}

fn assert_within(name: &str, eval: &Evaluation, max_deg: f64, max_m: f64) {
    assert!(
        eval.rre_deg < max_deg && eval.rte_m < max_m,
        "{name}: rotation error {:.3}° (max {max_deg}), translation error {:.4} m (max {max_m})",
        eval.rre_deg,
        eval.rte_m
    );
}

fn load(data: &Path, rel: &str) -> PointCloud {
    read_cloud(&data.join(rel)).unwrap()
}

#[test]
fn threedmatch_moved_pair() {
    let Some(data) = shared_data() else { return };
    let src = load(&data, "3dmatch/7-scenes-redkitchen/cloud_bin_1.ply");
    let tgt = load(&data, "3dmatch/moved-pair/cloud_bin_0_moved.ply");
    let gt = read_transform(&data.join("3dmatch/moved-pair/T_moved0_from_bin1.txt")).unwrap();
    assert_within("moved-pair", &register(&src, &tgt, &gt, 0.025), 15.0, 0.3);
}

#[test]
fn threedmatch_redkitchen_1_to_0() {
    let Some(data) = shared_data() else { return };
    let scene = data.join("3dmatch/7-scenes-redkitchen");
    let gt = read_gt_log(&scene.join("gt.log"))
        .unwrap()
        .into_iter()
        .find(|p| (p.i, p.j) == (0, 1))
        .unwrap()
        .t_i_from_j;
    let src = read_cloud(&scene.join("cloud_bin_1.ply")).unwrap();
    let tgt = read_cloud(&scene.join("cloud_bin_0.ply")).unwrap();
    assert_within("redkitchen 1->0", &register(&src, &tgt, &gt, 0.025), 15.0, 0.3);
}

#[test]
fn threedmatch_voxelized_pair() {
    let Some(data) = shared_data() else { return };
    let src = load(&data, "3dmatch/voxelized-pair/src.ply");
    let tgt = load(&data, "3dmatch/voxelized-pair/ref.ply");
    let gt = read_transform(&data.join("3dmatch/voxelized-pair/T_ref_from_src.txt")).unwrap();
    assert_within("voxelized-pair", &register(&src, &tgt, &gt, 0.025), 15.0, 0.3);
}

#[test]
fn bunny_scans() {
    let Some(data) = shared_data() else { return };
    let scans = data.join("bunny/scans");
    let poses = read_named_poses(&scans.join("poses_world_from_scan.txt")).unwrap();
    let pose = |name: &str| poses.iter().find(|(n, _)| n == name).unwrap().1;
    // Neighbouring views overlap; 000 and 180 see opposite sides of the bunny.
    for (src_name, tgt_name) in
        [("bun045.ply", "bun000.ply"), ("bun090.ply", "bun045.ply"), ("bun180.ply", "bun090.ply")]
    {
        let src = read_cloud(&scans.join(src_name)).unwrap();
        let tgt = read_cloud(&scans.join(tgt_name)).unwrap();
        let gt = pose(tgt_name).inverse() * pose(src_name);
        let eval = register(&src, &tgt, &gt, 0.002);
        assert_within(&format!("bunny {src_name} -> {tgt_name}"), &eval, 5.0, 0.005);
    }
}

#[test]
fn libpointmatcher_car() {
    let Some(data) = shared_data() else { return };
    let dir = data.join("lidar/libpointmatcher");
    let poses = msreg_io::read_pose_list_csv(&dir.join("carCloudList.csv")).unwrap();
    let pose = |name: &str| poses.iter().find(|(n, _)| n == name).unwrap().1;
    let src = read_cloud(&dir.join("car_cloud401.csv")).unwrap();
    let tgt = read_cloud(&dir.join("car_cloud400.csv")).unwrap();
    // The list gives each reading's pose in the frame of car_cloud400 (the identity).
    let gt = pose("car_cloud400.csv").inverse() * pose("car_cloud401.csv");
    // A 130 m outdoor sweep with no stated resolution: let the pipeline choose the voxel, and
    // hold it to the outdoor (ETH) success thresholds.
    let voxel =
        auto_base_voxel(&src, PipelineConfig::for_base_voxel(1.0, 0).fpfh_voxel_factor).unwrap();
    assert!(voxel > 0.1 && voxel < 1.0, "chosen voxel {voxel} m");
    assert_within("car 401 -> 400", &register(&src, &tgt, &gt, voxel), 4.0, 0.15);
}
