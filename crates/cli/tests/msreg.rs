//! The installed `msreg` binary, run from outside the checkout: `register`'s JSON contract
//! and exit codes, and where it finds the shipped model.
#![allow(clippy::unwrap_used, reason = "tests: a panic is a failure")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use msreg_geometry::PointCloud;
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_io::write_ply;

/// A scratch folder outside the repository, the binary's working directory.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("msreg-bin-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn msreg(cwd: &Path, args: &[&str], env: &[(&str, &Path)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_msreg"));
    command.current_dir(cwd).args(args).env_remove("MSREG_MODELS");
    for (key, value) in env {
        command.env(key, value);
    }
    command.output().unwrap()
}

/// The demo pair thinned to 1 cm, as `src.ply` and `tgt.ply` in `dir`.
fn write_pair(dir: &Path) {
    let pair = demo_pair(5).unwrap();
    let thin = |c: &PointCloud| voxelize(c, 0.01, VoxelMode::Representative).unwrap().cloud;
    write_ply(&dir.join("src.ply"), &thin(&pair.src)).unwrap();
    write_ply(&dir.join("tgt.ply"), &thin(&pair.tgt)).unwrap();
}

#[test]
fn register_prints_the_json_contract_from_outside_the_checkout() {
    let dir = scratch("json");
    write_pair(&dir);
    let o = msreg(&dir, &["register", "src.ply", "tgt.ply", "--voxel", "0.025", "--json"], &[]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    let expected = [
        "T_tgt_from_src",
        "descriptor",
        "estimator",
        "n_correspondences",
        "n_inliers",
        "n_src",
        "n_tgt",
        "ok",
        "refine",
        "stage_inliers",
        "timings_s",
        "voxel_auto",
        "voxel_m",
    ];
    assert_eq!(keys, expected, "{v}");
    assert_eq!(v["ok"], true);

    let o = msreg(&dir, &["register", "missing.ply", "tgt.ply", "--json"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.ply"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shipped_model_is_looked_up_in_msreg_models_first() {
    let dir = scratch("models");
    write_pair(&dir);
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    // Not a model file: the error must name the one found under $MSREG_MODELS.
    std::fs::write(models.join("msvconv-general-hist.safetensors"), b"not safetensors").unwrap();
    let args = ["register", "src.ply", "tgt.ply", "--descriptor", "msvconv", "--json"];
    let o = msreg(&dir, &args, &[("MSREG_MODELS", &models)]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains(&models.display().to_string()), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn help_lists_every_user_command() {
    let o = msreg(&std::env::temp_dir(), &["--help"], &[]);
    let help = String::from_utf8_lossy(&o.stdout);
    for command in [
        "register",
        "eval",
        "demo",
        "model-info",
        "udge-preview",
        "train",
        "pretrain",
        "udge",
        "simulate-scans",
        "simulate-rooms",
        "scale-correction",
    ] {
        assert!(help.contains(command), "{command}: {help}");
    }
    assert!(!help.contains("fixtures"), "repository tasks stay in cargo xtask: {help}");
}

#[test]
fn every_command_takes_the_same_estimator_names() {
    // One enum (msreg::EstimatorKind) behind every --estimator: an unknown name is refused
    // with the same list by register, eval and demo.
    for command in [
        &["register", "a.ply", "b.ply", "--estimator", "bogus"][..],
        &["eval", "--dataset", "pairs", "--root", ".", "--estimator", "bogus"],
        &["demo", "--estimator", "bogus"],
    ] {
        let o = msreg(&std::env::temp_dir(), command, &[]);
        assert_eq!(o.status.code(), Some(2), "{command:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains("ransac, teaser, fgr, sc2, mac"), "{command:?}: {stderr}");
    }
}

#[test]
fn sc2_and_mac_parameters_are_flags_that_reach_the_estimator() {
    let dir = scratch("estimator-flags");
    write_pair(&dir);
    // Out-of-range values reach the estimator's own check: exit 2, the field named.
    for (extra, field) in [
        (&["--estimator", "sc2", "--sc2-consensus-size", "2"][..], "consensus_size"),
        (&["--estimator", "mac", "--mac-max-graph-nodes", "2"], "max_graph_nodes"),
        (&["--estimator", "sc2", "--sc2-compatibility-m=-1"], "compatibility_m"),
    ] {
        let mut args = vec!["register", "src.ply", "tgt.ply", "--voxel", "0.025"];
        args.extend_from_slice(extra);
        let o = msreg(&dir, &args, &[]);
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains(field), "{extra:?}: {stderr}");
    }
    let demo = ["demo", "--estimator", "sc2", "--sc2-consensus-size", "2", "--out-dir", "demo"];
    let o = msreg(&dir, &demo, &[]);
    assert_eq!(o.status.code(), Some(2), "demo");
    assert!(String::from_utf8_lossy(&o.stderr).contains("consensus_size"), "demo");
    let ok = ["register", "src.ply", "tgt.ply", "--voxel", "0.025", "--estimator", "sc2"];
    let o = msreg(&dir, &[&ok[..], &["--sc2-consensus-size", "30"]].concat(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_error_names_its_cause_once() {
    let o = msreg(&std::env::temp_dir(), &["register", "missing-src.ply", "b.ply"], &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(stderr.matches("No such file or directory").count(), 1, "{stderr}");
}

#[test]
fn register_knn_gives_the_estimator_more_matches_than_the_mutual_test() {
    let dir = scratch("knn");
    write_pair(&dir);
    let correspondences = |extra: &[&str]| {
        let mut args = vec!["register", "src.ply", "tgt.ply", "--voxel", "0.025", "--json"];
        args.extend_from_slice(extra);
        let o = msreg(&dir, &args, &[]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (o.status.code(), v["n_correspondences"].as_u64().unwrap_or(0))
    };
    let (code, mutual) = correspondences(&[]);
    assert_eq!(code, Some(0));
    let (_, knn) = correspondences(&["--knn", "3"]);
    assert!(knn > mutual, "knn {knn} vs mutual {mutual}");
    let o = msreg(&dir, &["register", "src.ply", "tgt.ply", "--knn", "0"], &[]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn register_verifies_by_free_space_with_sensors_at_the_origin() {
    let dir = scratch("free-space");
    write_pair(&dir);
    let mut args = vec!["register", "src.ply", "tgt.ply", "--voxel", "0.025", "--json"];
    args.extend_from_slice(&["--estimator", "sc2", "--verify", "3", "--sensors-at-origin"]);
    let o = msreg(&dir, &args, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ok"], serde_json::Value::Bool(true), "{v}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn room_objects_and_the_laser_need_simulated_rooms() {
    let dir = scratch("laser-without-rooms");
    write_pair(&dir);
    for extra in [
        &["--simulated-laser", "0.5"][..],
        &["--simulated-meshes", "m.off"],
        &["--simulated-objects", "0.5"],
    ] {
        let mut args =
            vec!["udge", "--model", "m.safetensors", "--preset", "3dmatch", "--scans", "src.ply"];
        args.extend_from_slice(&["--steps", "1", "--out", "out.safetensors"]);
        args.extend_from_slice(extra);
        let o = msreg(&dir, &args, &[]);
        assert_ne!(o.status.code(), Some(0), "{extra:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains("give --simulated-rooms N too"), "{extra:?}: {stderr}");
    }
}

#[test]
fn simulated_turntable_scans_lie_on_the_mesh_under_their_poses() {
    let dir = scratch("simulate-scans");
    // A unit cube as an OFF mesh: 8 corners, 12 triangles.
    let mut off = String::from("OFF\n8 12 0\n");
    for i in 0..8 {
        off.push_str(&format!("{} {} {}\n", i & 1, (i >> 1) & 1, i >> 2));
    }
    for [a, b, c] in [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ] {
        off.push_str(&format!("3 {a} {b} {c}\n"));
    }
    std::fs::write(dir.join("cube.off"), off).unwrap();
    let args = [
        "simulate-scans",
        "cube.off",
        "--out",
        "scans",
        "--views",
        "3",
        // view_002 then looks from 90° round, where the camera's rotation is a half turn
        // (a pose the reader once took for the identity)
        "--step-deg",
        "45",
        "--diagonal-m",
        "0.5",
        "--resolution",
        "80",
        "60",
    ];
    let o = msreg(&dir, &args, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let poses = msreg_io::read_named_poses(&dir.join("scans/poses_world_from_scan.txt")).unwrap();
    let names: Vec<&str> = poses.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["view_000.ply", "view_001.ply", "view_002.ply"]);
    // The cube of side 0.5/√3 centred on the origin: under its pose every point of a view
    // is on the surface (up to the 0.2 mm range noise).
    let half_side = 0.25 / 3f64.sqrt();
    for (name, pose) in &poses {
        let scan = msreg_io::read_cloud(&dir.join("scans").join(name)).unwrap();
        assert!(scan.len() > 100, "{name}: {} points", scan.len());
        for i in 0..scan.len() {
            let w = pose * scan.position_f64(i);
            assert!((w.coords.abs().max() - half_side).abs() < 2e-3, "{name}: {w:?}");
        }
    }
    let o = msreg(&dir, &["simulate-scans", "cube.off", "--out", "none", "--views", "0"], &[]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulated_room_pairs_overlap_under_their_poses_and_differ_by_room_seed() {
    let dir = scratch("simulate-rooms");
    let rooms = |out: &str, room_seed: &str| {
        let args = ["simulate-rooms", "--out", out, "--rooms", "2", "--room-seed", room_seed];
        let o = msreg(&dir, &args, &[]);
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    };
    rooms("a", "7");
    for room in ["room-000", "room-001"] {
        let folder = dir.join("a").join(room);
        let poses = msreg_io::read_named_poses(&folder.join("poses_world_from_scan.txt")).unwrap();
        let names: Vec<&str> = poses.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["view_000.ply", "view_001.ply"]);
        assert_eq!(poses[0].1, nalgebra::Isometry3::identity(), "world = the source's frame");
        let [src, tgt] = ["view_000.ply", "view_001.ply"]
            .map(|n| msreg_io::read_cloud(&folder.join(n)).unwrap());
        // Distinct scans (two samplings of the room), overlapping as --min-overlap (0.5)
        // asks under the written poses, measured from the first view: a wrong pose would
        // leave almost nothing within 5 cm.
        assert_ne!(src.positions(), tgt.positions());
        let world_tgt: Vec<_> =
            (0..tgt.len()).map(|i| (poses[1].1 * tgt.position_f64(i)).cast::<f32>()).collect();
        let tree = msreg_geometry::neighbors::KdTree3::new(&world_tgt).unwrap();
        let close = (0..src.len())
            .filter(|&i| {
                tree.nearest(&src.position_f64(i).cast::<f32>()).distance_sq <= 0.05f32.powi(2)
            })
            .count();
        assert!(close as f64 > 0.5 * src.len() as f64, "{room}: {close} of {}", src.len());
    }
    rooms("b", "8");
    let [a, b] = ["a", "b"]
        .map(|o| msreg_io::read_cloud(&dir.join(o).join("room-000/view_000.ply")).unwrap());
    assert_ne!(a.positions(), b.positions(), "another room seed, another room");
    for bad in [&["--rooms", "0"][..], &["--min-overlap", "1"]] {
        let mut args = vec!["simulate-rooms", "--out", "none"];
        args.extend_from_slice(bad);
        assert_eq!(msreg(&dir, &args, &[]).status.code(), Some(2), "{bad:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn scale_correction_writes_a_model_that_records_its_scale() {
    let dir = scratch("scale-correction");
    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/msvconv-general-hist.safetensors");
    let shipped = shipped.to_str().unwrap();
    let args =
        ["scale-correction", "--model", shipped, "--scale", "0.5", "--out", "half.safetensors"];
    let o = msreg(&dir, &args, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let notes_of = |model: &str| -> serde_json::Value {
        let o = msreg(&dir, &["model-info", "--model", model, "--json"], &[]);
        let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        info["provenance"]["notes"].clone()
    };
    let scale = |notes: &serde_json::Value| -> f64 {
        let s = notes["correction_scale"].as_str().unwrap_or("");
        s.parse().unwrap_or_else(|_| panic!("no correction_scale in {notes}"))
    };
    let notes = notes_of("half.safetensors");
    // The shipped file is scaled already: scales compose.
    assert_eq!(scale(&notes), scale(&notes_of(shipped)) * 0.5);
    assert_eq!(notes["scaled_from"], shipped);
    let o = msreg(
        &dir,
        &["scale-correction", "--model", shipped, "--scale", "2", "--out", "x.safetensors"],
        &[],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not in [0, 1]"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_training_run_under_a_split_refuses_held_out_inputs() {
    // A data folder with training, validation and test scans, and a split naming them.
    let root = scratch("split-root");
    for group in ["train", "val", "test"] {
        std::fs::create_dir_all(root.join(group)).unwrap();
        write_pair(&root.join(group));
    }
    let split = root.join("split.toml");
    let groups =
        "train = [\"train/*.ply\"]\nvalidation = [\"val/*.ply\"]\ntest = [\"test/*.ply\"]\n";
    std::fs::write(&split, format!("name = \"t\"\n{groups}")).unwrap();
    let (split, data) = (split.display().to_string(), root.display().to_string());
    let test_scan = root.join("test/src.ply").display().to_string();
    let test_dir = root.join("test").display().to_string();
    let train_scan = root.join("train/src.ply").display().to_string();
    let val_scan = root.join("val/src.ply").display().to_string();
    let udge = |scans: &[&str], meshes: &[&str]| {
        let mut args = vec!["udge", "--model", "m.safetensors", "--preset", "3dmatch"];
        args.extend(["--split", &split, "--data-root", &data]);
        args.extend(["--steps", "1", "--out", "o.safetensors", "--scans"]);
        args.extend(scans);
        if !meshes.is_empty() {
            args.extend(["--simulated-rooms", "1", "--simulated-meshes"]);
            args.extend(meshes);
        }
        let o = msreg(&root, &args, &[]);
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    for (scans, meshes) in [
        (vec![train_scan.as_str(), &test_scan], vec![]),
        (vec![&test_dir], vec![]),
        (vec![&train_scan], vec![test_scan.as_str()]),
    ] {
        let (code, stderr) = udge(&scans, &meshes);
        assert_ne!(code, Some(0), "{scans:?} {meshes:?}");
        assert!(stderr.contains("`test` group"), "{scans:?} {meshes:?}: {stderr}");
    }
    // A validation file is a scan to validate on, never a mesh to build scenes from.
    let (code, stderr) = udge(&[&train_scan], &[&val_scan]);
    assert_ne!(code, Some(0));
    assert!(stderr.contains("`validation` group") && stderr.contains("train meshes"), "{stderr}");
    // Training and validation scans pass the check (and the run fails later, for other reasons).
    let (_, stderr) = udge(&[&train_scan], &[]);
    assert!(!stderr.contains("group") && stderr.contains("1 unlabelled scans"), "{stderr}");
    let (_, stderr) = udge(&[&train_scan, &val_scan], &[]);
    assert!(!stderr.contains("group") && stderr.contains("2 unlabelled scans"), "{stderr}");
}
