//! Every loader on small folders written by the test, with hand-checked ground truth.

use std::fmt::Write as _;
use std::path::Path;

use msreg_bench::datasets::{CloudSource, Dataset, LoadOptions, load, load_fragment};
use msreg_geometry::PointCloud;
use msreg_geometry::transform::{matrix_rows, rotation_error_deg, translation_error_m};
use msreg_io::write_ply;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::temp_dir;

fn tiny_cloud(offset: f32) -> PointCloud {
    PointCloud::new(vec![
        Point3::new(offset, 0.0, 1.0),
        Point3::new(offset + 1.0, 0.0, 1.0),
        Point3::new(offset, 2.0, 1.5),
    ])
}

fn matrix_text(t: &Isometry3<f64>) -> String {
    matrix_rows(t).iter().map(|r| format!("{} {} {} {}\n", r[0], r[1], r[2], r[3])).collect()
}

fn same(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    rotation_error_deg(a, b) < 1e-6 && translation_error_m(a, b) < 1e-9
}

#[test]
fn threedmatch_folder_pairs_skips_and_information() {
    let root = temp_dir("3dm");
    let scene = root.join("sun3d-hotel_uc-scan3");
    std::fs::create_dir_all(&scene).unwrap();
    for k in [0, 1, 3] {
        write_ply(&scene.join(format!("cloud_bin_{k}.ply")), &tiny_cloud(k as f32)).unwrap();
    }
    let m = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.0, 0.0, 0.4));
    let mut log = String::new();
    let mut info = String::new();
    for (i, j) in [(0, 1), (0, 2), (1, 3)] {
        let _ = write!(log, "{i} {j} 4\n{}", matrix_text(&m));
        let _ = writeln!(info, "{i} {j} 4");
        for r in 0..6 {
            let row: Vec<String> = (0..6)
                .map(|c| if r == c { format!("{}", 1 + i + j) } else { "0".into() })
                .collect();
            let _ = writeln!(info, "{}", row.join("\t"));
        }
    }
    std::fs::write(scene.join("gt.log"), log).unwrap();
    std::fs::write(scene.join("gt.info"), info).unwrap();
    let list = load(Dataset::ThreeDMatch, &root, &LoadOptions::standard()).unwrap();
    assert_eq!(list.pairs.len(), 2);
    let skipped_pair: Vec<_> = list.skipped.iter().filter(|s| s.item.starts_with("pair")).collect();
    assert_eq!(skipped_pair.len(), 1);
    assert_eq!(skipped_pair[0].item, "pair 0 2");
    assert_eq!(skipped_pair[0].reason, "fragment 2 missing");
    assert_eq!(list.skipped.iter().filter(|s| s.item == "scene").count(), 7);
    let p = &list.pairs[1];
    assert_eq!((p.src.id.as_str(), p.tgt.id.as_str(), p.pair_id.as_str()), ("3", "1", "1_3"));
    assert!(!p.consecutive && list.pairs[0].consecutive);
    assert_eq!(p.information.unwrap()[(0, 0)], 5.0);
    assert!(same(&p.t_tgt_from_src, &m));
    // Without gt.info the pairs stay, without information, and the absence is reported.
    std::fs::remove_file(scene.join("gt.info")).unwrap();
    let list = load(Dataset::ThreeDMatch, &scene, &LoadOptions::standard()).unwrap();
    assert!(list.pairs.iter().all(|p| p.information.is_none()));
    assert!(list.skipped.iter().any(|s| s.item == "gt.info"));
    // A malformed gt.log is an error, not a skip.
    std::fs::write(scene.join("gt.log"), "0 1 4\n1 0 0\n").unwrap();
    assert!(load(Dataset::ThreeDMatch, &scene, &LoadOptions::standard()).is_err());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn fontana_applies_the_misplacement_to_the_source() {
    let root = temp_dir("fontana");
    let seq = root.join("stairs");
    std::fs::create_dir_all(&seq).unwrap();
    write_ply(&seq.join("a.ply"), &tiny_cloud(0.0)).unwrap();
    write_ply(&seq.join("b.ply"), &tiny_cloud(0.0)).unwrap();
    let m = Isometry3::new(Vector3::new(5.0, -1.0, 2.0), Vector3::new(0.3, -0.2, 1.0));
    let rows = matrix_rows(&m);
    let t12: Vec<String> = rows[..3].iter().flatten().map(|v| format!("{v}")).collect();
    let text = format!(
        "id source target overlap t1 t2 t3 t4 t5 t6 t7 t8 t9 t10 t11 t12\n\
         7 a.ply b.ply 0.61 {}\n8 a.ply absent.ply 0.5 {}\n",
        t12.join(" "),
        t12.join(" ")
    );
    std::fs::write(root.join("stairs_global.txt"), text).unwrap();
    let list = load(Dataset::Eth, &root, &LoadOptions::standard()).unwrap();
    assert_eq!(list.pairs.len(), 1);
    assert!(
        list.skipped
            .iter()
            .any(|s| s.item == "problem 8" && s.reason.contains("absent.ply missing"))
    );
    assert_eq!(list.skipped.iter().filter(|s| s.item == "sequence").count(), 7);
    let p = &list.pairs[0];
    assert_eq!(p.pair_id, "7");
    assert!(same(&p.src.t_applied.unwrap(), &m));
    assert!(same(&p.t_tgt_from_src, &m.inverse()));
    // The loaded source is the misplaced cloud; the ground truth puts it back onto the target.
    let src = load_fragment(&p.src).unwrap();
    let tgt = load_fragment(&p.tgt).unwrap();
    for (s, t) in src.positions().iter().zip(tgt.positions()) {
        let back = p.t_tgt_from_src * s.cast::<f64>();
        assert!((back - t.cast::<f64>()).norm() < 1e-5);
    }
    let bad = "id source\n1 a.ply b.ply 0.5 1 0 0\n";
    std::fs::write(root.join("stairs_global.txt"), bad).unwrap();
    let err = load(Dataset::Eth, &root, &LoadOptions::standard()).unwrap_err().to_string();
    assert!(err.contains(":2:") && err.contains("7 fields"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

fn write_depth(path: &Path, value_at: impl Fn(u32, u32) -> u16) {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(4, 3, |u, v| {
        image::Luma([value_at(u, v)])
    });
    img.save(path).unwrap();
}

#[test]
fn raw_tum_associates_nearest_poses_and_back_projects_by_hand() {
    let root = temp_dir("tum");
    let seq = root.join("rgbd_dataset_freiburg1_xyz");
    std::fs::create_dir_all(seq.join("depth")).unwrap();
    // Frame 1 has depth 5000 (1 m) at pixel (2, 1) only; frames 0 and 2 everywhere 10000.
    write_depth(&seq.join("depth/0.png"), |_, _| 10_000);
    write_depth(&seq.join("depth/1.png"), |u, v| if (u, v) == (2, 1) { 5000 } else { 0 });
    write_depth(&seq.join("depth/2.png"), |_, _| 10_000);
    std::fs::write(
        seq.join("depth.txt"),
        "# depth maps\n100.000 depth/0.png\n100.500 depth/1.png\n101.000 depth/2.png\n102.000 depth/3.png\n",
    )
    .unwrap();
    // Poses: the camera at x = 0 (t = 99.99), x = 1 (t = 100.51, the one nearest 100.5, not
    // 100.47), and x = 3 (t = 101.2, too far from 101.0 and 102.0).
    std::fs::write(
        seq.join("groundtruth.txt"),
        "# timestamp tx ty tz qx qy qz qw\n99.99 0 0 0 0 0 0 1\n100.47 0.5 0 0 0 0 0 1\n\
         100.51 1 0 0 0 0 0 1\n101.2 3 0 0 0 0 0 1\n",
    )
    .unwrap();
    let list = load(Dataset::Tum, &root, &LoadOptions::standard()).unwrap();
    assert_eq!(list.pairs.len(), 1);
    assert!(
        list.skipped.iter().any(|s| s.item == "frame depth/2.png" && s.reason.contains("0.02 s"))
    );
    assert!(list.skipped.iter().any(|s| s.item == "frame depth/3.png"));
    let p = &list.pairs[0];
    // Source frame 1 at x = 1, target frame 0 at x = 0: p_tgt = p_src + (1, 0, 0).
    assert!(same(&p.t_tgt_from_src, &Isometry3::translation(1.0, 0.0, 0.0)));
    let CloudSource::Depth(frame) = &p.src.source else { panic!("depth source") };
    assert_eq!((frame.intrinsics.fx, frame.intrinsics.cy), (517.3, 255.3));
    let cloud = load_fragment(&p.src).unwrap();
    assert_eq!(cloud.len(), 1);
    let q = cloud.positions()[0];
    let (x, y) = ((2.0 - 318.6) / 517.3, (1.0 - 255.3) / 516.5);
    assert!((f64::from(q.x) - x).abs() < 1e-6 && (f64::from(q.y) - y).abs() < 1e-6 && q.z == 1.0);
    assert_eq!(load_fragment(&p.tgt).unwrap().len(), 12);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn scans_and_pair_lists_derive_relative_poses() {
    let root = temp_dir("scans");
    for name in ["s0.ply", "s1.ply"] {
        write_ply(&root.join(name), &tiny_cloud(0.0)).unwrap();
    }
    let w0 = Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 0.5, 0.0));
    let w1 = Isometry3::new(Vector3::new(0.0, 2.0, 0.0), Vector3::new(0.1, 0.0, 0.0));
    let poses = format!(
        "s0.ply\n{}s1.ply\n{}gone.ply\n{}",
        matrix_text(&w0),
        matrix_text(&w1),
        matrix_text(&w1)
    );
    std::fs::write(root.join("poses_world_from_scan.txt"), poses).unwrap();
    let list = load(Dataset::Scans, &root, &LoadOptions::standard()).unwrap();
    assert_eq!(list.pairs.len(), 1);
    assert!(same(&list.pairs[0].t_tgt_from_src, &(w0.inverse() * w1)));
    assert!(list.skipped.iter().any(|s| s.item == "gone.ply"));

    std::fs::write(root.join("T_s0_from_s1.txt"), matrix_text(&w1)).unwrap();
    let pairs_file = root.join("pairs.txt");
    std::fs::write(&pairs_file, "# scene src tgt gt\nmine s1.ply s0.ply T_s0_from_s1.txt\nmine nope.ply s0.ply T_s0_from_s1.txt\n").unwrap();
    let options = LoadOptions { pair_list: Some(pairs_file.clone()), ..LoadOptions::standard() };
    let list = load(Dataset::Pairs, &root, &options).unwrap();
    assert_eq!(list.pairs.len(), 1);
    assert!(same(&list.pairs[0].t_tgt_from_src, &w1));
    assert_eq!(list.skipped.len(), 1);
    std::fs::write(&pairs_file, "mine s1.ply\n").unwrap();
    assert!(load(Dataset::Pairs, &root, &options).is_err());
    std::fs::remove_dir_all(&root).unwrap();
}
