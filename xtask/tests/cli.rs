//! The CLI contract of `cargo xtask register`: one JSON object with `--json`, exit status 0 /
//! 1 / 2, errors naming the file; and of `cargo xtask eval`: the files it writes, resuming.
#![allow(
    clippy::unwrap_used,
    clippy::print_stderr,
    reason = "tests: a panic is a failure, and a skipped test says why"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use msreg_geometry::PointCloud;
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::transform::matrix_rows;
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_io::write_ply;

fn xtask(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("msreg-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The demo pair thinned to 1 cm, written as PLY, with its ground truth.
fn write_pair(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let pair = demo_pair(5).unwrap();
    let thin = |c: &PointCloud| voxelize(c, 0.01, VoxelMode::Representative).unwrap().cloud;
    let (src, tgt, gt) = (dir.join("src.ply"), dir.join("tgt.ply"), dir.join("gt.txt"));
    write_ply(&src, &thin(&pair.src)).unwrap();
    write_ply(&tgt, &thin(&pair.tgt)).unwrap();
    let rows = matrix_rows(&pair.t_tgt_from_src);
    let text: String = std::iter::once("# T_tgt_from_src\n".to_string())
        .chain(rows.iter().map(|r| format!("{} {} {} {}\n", r[0], r[1], r[2], r[3])))
        .collect();
    std::fs::write(&gt, text).unwrap();
    (src, tgt, gt)
}

#[test]
fn register_json_reports_a_valid_transform_and_its_errors() {
    let dir = scratch("json");
    let (src, tgt, gt) = write_pair(&dir);
    let out = dir.join("aligned.ply");
    let o = xtask(&[
        "register".as_ref(),
        src.as_os_str(),
        tgt.as_os_str(),
        "--voxel".as_ref(),
        "0.025".as_ref(),
        "--gt".as_ref(),
        gt.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--json".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1, "exactly one JSON line: {stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["ok"], true);
    assert_eq!(v["descriptor"], "fpfh");
    assert_eq!(v["estimator"], "ransac");
    assert_eq!(v["T_tgt_from_src"].as_array().unwrap().len(), 4);
    for key in ["n_src", "n_tgt", "n_correspondences", "n_inliers"] {
        assert!(v[key].as_u64().unwrap() > 0, "{key}");
    }
    for key in ["load", "preprocess", "describe", "match", "estimate", "refine", "total"] {
        assert!(v["timings_s"][key].as_f64().unwrap() >= 0.0, "timing {key}");
    }
    assert!(v["eval"]["rre_deg"].as_f64().unwrap() < 2.0, "{v}");
    assert!(v["eval"]["rte_m"].as_f64().unwrap() < 0.05, "{v}");
    let ratio = v["eval"]["inlier_ratio"].as_f64().unwrap();
    assert!(ratio > 0.0 && ratio <= 1.0);
    assert!(out.is_file());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn register_without_voxel_chooses_one_and_says_so() {
    let dir = scratch("auto");
    let (src, tgt, _) = write_pair(&dir);
    let o = xtask(&["register".as_ref(), src.as_os_str(), tgt.as_os_str(), "--json".as_ref()]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["voxel_auto"], true);
    let voxel = v["voxel_m"].as_f64().unwrap();
    assert!(voxel > 0.005 && voxel < 0.1, "chosen voxel {voxel}");
    assert!(v.get("eval").is_none(), "no eval without --gt");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn no_accepted_transform_exits_with_one_and_still_prints_json() {
    // No estimate of this pair has a million inliers: the transform is rejected.
    let dir = scratch("invalid");
    let (src, tgt, _) = write_pair(&dir);
    let o = xtask(&[
        "register".as_ref(),
        src.as_os_str(),
        tgt.as_os_str(),
        "--voxel".as_ref(),
        "0.025".as_ref(),
        "--min-inliers".as_ref(),
        "1000000".as_ref(),
        "--json".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(1), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ok"], false);
    assert!(v["n_inliers"].as_u64().unwrap() > 0);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_input_exits_with_two_and_names_the_file() {
    let dir = scratch("bad");
    let missing = dir.join("does-not-exist.ply");
    let o = xtask(&["register".as_ref(), missing.as_os_str(), missing.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does-not-exist.ply"));

    let garbage = dir.join("garbage.ply");
    std::fs::write(&garbage, b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
        .unwrap();
    let o = xtask(&["register".as_ref(), garbage.as_os_str(), garbage.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("garbage.ply"));

    let o = xtask(&["register".as_ref(), garbage.as_os_str()]);
    assert_eq!(o.status.code(), Some(2), "usage error");
    let o = xtask(&[
        "register".as_ref(),
        garbage.as_os_str(),
        garbage.as_os_str(),
        "--voxel".as_ref(),
        "-1".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(2), "negative voxel");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn udge_preview_writes_pairs_with_coloured_positives() {
    let Some(data) = msreg_tests::shared_data() else { return };
    let eth = data.join("eth/gazebo_summer");
    let out = scratch("udge");
    let o = xtask(&[
        "udge-preview".as_ref(),
        "--scans".as_ref(),
        eth.as_os_str(),
        "--preset".as_ref(),
        "eth".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--pairs".as_ref(),
        "2".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let files: Vec<&str> = std::str::from_utf8(&o.stdout).unwrap().lines().collect();
    assert_eq!(files.len(), 6, "two pairs, two PLY files and a PNG each: {files:?}");
    for png in files.iter().filter(|f| f.ends_with(".png")) {
        assert!(std::fs::metadata(png).unwrap().len() > 1000, "{png}");
    }
    for f in files.iter().filter(|f| f.ends_with(".ply")) {
        let cloud = msreg_io::read_cloud(Path::new(f)).unwrap();
        let colors = cloud.colors().unwrap();
        let grey = colors.iter().filter(|c| c[0] == c[1] && c[1] == c[2]).count();
        assert!(grey < colors.len(), "{f}: some points are coloured as positives");
    }
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn register_with_teaser_and_fgr_reports_stage_inliers() {
    let dir = scratch("estimators");
    let (src, tgt, gt) = write_pair(&dir);
    for (estimator, stages) in
        [("teaser", &["max_clique", "rotation", "translation"][..]), ("fgr", &["fgr"][..])]
    {
        let o = xtask(&[
            "register".as_ref(),
            src.as_os_str(),
            tgt.as_os_str(),
            "--voxel".as_ref(),
            "0.025".as_ref(),
            "--gt".as_ref(),
            gt.as_os_str(),
            "--estimator".as_ref(),
            estimator.as_ref(),
            "--noise-bound".as_ref(),
            "0.05".as_ref(),
            "--max-clique-time-limit".as_ref(),
            "30".as_ref(),
            "--json".as_ref(),
        ]);
        let stdout = String::from_utf8(o.stdout).unwrap();
        let v: serde_json::Value = serde_json::from_str(stdout.trim())
            .unwrap_or_else(|e| panic!("{estimator}: {e}: {stdout}"));
        assert_eq!(v["estimator"], estimator);
        let mut reported: Vec<&str> =
            v["stage_inliers"].as_object().unwrap().keys().map(String::as_str).collect();
        reported.sort_unstable();
        let mut expected = stages.to_vec();
        expected.sort_unstable();
        assert_eq!(reported, expected, "{estimator}");
        assert_eq!(
            v["stage_inliers"][stages[stages.len() - 1]],
            v["n_inliers"],
            "{estimator}: the last stage's inliers are the estimate's"
        );
        if estimator == "teaser" {
            assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
            assert_eq!(v["ok"], true);
            assert!(v["eval"]["rre_deg"].as_f64().unwrap() < 5.0, "{v}");
        }
    }
}

#[test]
fn model_info_counts_the_paper_configuration() {
    let config =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/model/ms_svconv_b2cm_x2_3head.toml");
    let o =
        xtask(&["model-info".as_ref(), "--config".as_ref(), config.as_os_str(), "--json".as_ref()]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["params"], 9_137_152);
    assert_eq!(report["heads"], 3);
    let o = xtask(&["model-info".as_ref(), "--config".as_ref(), "absent.toml".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent.toml"));
}

#[test]
fn register_with_a_learned_model_file() {
    let dir = scratch("msvconv");
    let (src, tgt, gt) = write_pair(&dir);
    // A random tiny model: the contract (JSON, descriptor name, grids) is what is tested here;
    // registration quality belongs to the trained models.
    let config = msreg_model::ModelConfig {
        name: "tiny".into(),
        grid_sizes_m: vec![0.05, 0.1],
        shared_weights: true,
        width: 0.125,
        descriptor_dim: 32,
        fpfh_input: None,
    };
    let model = dir.join("tiny.safetensors");
    let trainer = msreg_model::trainer::Trainer::new(
        &config,
        msreg_model::trainer::TrainConfig::from_scratch(0, 1),
    )
    .unwrap();
    trainer.save_model(&model).unwrap();
    // Registers src onto tgt with the learned descriptor and `extra` flags: the JSON report.
    let register = |extra: &[&std::ffi::OsStr]| -> serde_json::Value {
        let mut a: Vec<&std::ffi::OsStr> = vec!["register".as_ref(), src.as_os_str()];
        a.extend([tgt.as_os_str(), "--descriptor".as_ref(), "msvconv".as_ref()]);
        a.extend(extra);
        a.push("--json".as_ref());
        let o = xtask(&a);
        let status = o.status.code();
        assert!(matches!(status, Some(0 | 1)), "stderr: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let report =
        register(&["--model".as_ref(), model.as_os_str(), "--gt".as_ref(), gt.as_os_str()]);
    assert_eq!(report["descriptor"], "msvconv");
    assert!((report["voxel_m"].as_f64().unwrap() - 0.05).abs() < 1e-6, "{report}");
    assert!(report["n_correspondences"].as_u64().unwrap() > 0);
    // Without --model the shipped general model describes, on its own grids.
    let report = register(&[]);
    assert_eq!(report["descriptor"], "msvconv");
    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/msvconv-general-hist.safetensors");
    let (_, file) = msreg_model::MsSvConvExtractor::from_file(&shipped).unwrap();
    let finest = file.config.grid_sizes_m[0];
    assert!((report["voxel_m"].as_f64().unwrap() - finest).abs() < 1e-6, "{report}");
}

/// `cargo xtask eval` end to end through the CLI: a one-pair list, the files it writes, the
/// resume on a second run, and the clear error for the descriptor this build lacks.
#[test]
fn eval_writes_table_plot_and_json_lines_and_resumes() {
    let dir = scratch("eval");
    write_pair(&dir);
    std::fs::write(dir.join("pairs.txt"), "demo src.ply tgt.ply gt.txt\n").unwrap();
    let out = dir.join("out");
    let args = |extra: &[&str]| {
        let mut a: Vec<std::ffi::OsString> =
            ["eval", "--dataset", "pairs", "--voxel", "0.025", "--quiet"]
                .iter()
                .map(Into::into)
                .collect();
        a.extend(["--root".into(), dir.clone().into_os_string()]);
        a.extend(["--out".into(), out.clone().into_os_string()]);
        a.extend(extra.iter().map(Into::into));
        a
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        xtask(&a.iter().map(std::ffi::OsString::as_os_str).collect::<Vec<_>>())
    };
    let list = dir.join("pairs.txt");
    let o = run(&["--pairs", list.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("| demo | 1 | 0 |"), "{stdout}");
    let prefix = format!("pairs-{}-", dir.file_name().unwrap().to_string_lossy());
    for name in ["fpfh-ransac.md", "fpfh-ransac.jsonl"] {
        assert!(out.join(format!("{prefix}{name}")).is_file(), "{prefix}{name}");
    }
    for name in ["fmr", "success", "inliers"] {
        let png = image::open(out.join(format!("{prefix}{name}.png"))).unwrap();
        assert!(png.width() > 1000, "{name}: {}", png.width());
        assert!(out.join(format!("{prefix}{name}.svg")).is_file());
    }
    let o = run(&["--pairs", list.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("(1 resumed)"));
    // A second method on the same folder joins the charts: one line (or bar) per method.
    let o = run(&["--pairs", list.to_str().unwrap(), "--estimator", "teaser"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    for name in ["fmr", "success", "inliers"] {
        let svg = std::fs::read_to_string(out.join(format!("{prefix}{name}.svg"))).unwrap();
        assert!(
            svg.contains(">fpfh-ransac</text>") && svg.contains(">fpfh-teaser</text>"),
            "{svg}"
        );
    }
    let table = std::fs::read_to_string(out.join(format!("{prefix}methods.md"))).unwrap();
    let rows: Vec<&str> = table.lines().skip(2).collect();
    assert_eq!(rows.len(), 2, "{table}");
    assert!(
        rows[0].starts_with("| fpfh-ransac | 1 |") && rows[1].starts_with("| fpfh-teaser | 1 |")
    );

    let o =
        run(&["--pairs", list.to_str().unwrap(), "--descriptor", "msvconv", "--model", "m.bin"]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("m.bin"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_writes_a_self_describing_model_and_resumes() {
    let dir = scratch("train");
    let config = dir.join("tiny.toml");
    std::fs::write(&config, "name = \"tiny\"\ngrid_sizes_m = [0.06, 0.12]\nwidth = 0.125\n")
        .unwrap();
    let (ckpt, out) = (dir.join("run.ckpt"), dir.join("tiny.safetensors"));
    let train = |extra: &[&str]| {
        let mut a: Vec<std::ffi::OsString> =
            ["train", "--preset", "modelnet", "--shapes", "4"].iter().map(Into::into).collect();
        a.extend(["--batch", "1", "--val-pairs", "1", "--validate-every", "2"].map(Into::into));
        a.extend(["--checkpoint".into(), ckpt.clone().into_os_string()]);
        a.extend(["--out".into(), out.clone().into_os_string()]);
        a.extend(extra.iter().map(Into::into));
        xtask(&a.iter().map(std::ffi::OsString::as_os_str).collect::<Vec<_>>())
    };
    let o = train(&["--config", config.to_str().unwrap(), "--steps", "2"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let o = train(&["--resume", "--steps", "3"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let info =
        xtask(&["model-info".as_ref(), "--model".as_ref(), out.as_os_str(), "--json".as_ref()]);
    let report: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(report["name"], "tiny");
    assert_eq!(report["provenance"]["steps"], 3, "{report}");
    assert!(report["provenance"]["metrics"]["val_mean_inlier_ratio"].is_number(), "{report}");
    assert!(report["provenance"]["training_data"][0].as_str().unwrap().contains("procedural"));
    // The resumed model records both commands and the time of both runs.
    let created_by = report["provenance"]["created_by"].as_str().unwrap();
    assert!(created_by.contains("--config") && created_by.contains("; then "), "{created_by}");
    assert!(created_by.find("--config") < created_by.find("--resume"), "{created_by}");
    // The checkpoint carries the same totals, so a further --resume adds to them.
    let checkpoint = serde_json::from_slice::<serde_json::Value>(
        &xtask(&["model-info".as_ref(), "--model".as_ref(), ckpt.as_os_str(), "--json".as_ref()])
            .stdout,
    )
    .unwrap();
    let wall = |r: &serde_json::Value| {
        r["provenance"]["notes"]["wall_s"].as_str().unwrap().parse::<f64>().unwrap()
    };
    assert!(
        wall(&report) > 0.0 && (wall(&checkpoint) - wall(&report)).abs() < 1e-9,
        "{checkpoint}"
    );
    assert_eq!(checkpoint["provenance"]["created_by"], report["provenance"]["created_by"]);
    let o = train(&["--steps", "1"]);
    assert_eq!(o.status.code(), Some(2), "no --config, --init or --resume is a usage error");
    let turntable = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/udge/turntable.toml");
    let o = train(&["--resume", "--steps", "4", "--pairs-config", turntable.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "resuming with other pairs is refused: {stderr}");
    assert!(stderr.contains("`modelnet`") && stderr.contains("`turntable`"), "{stderr}");
    let absent = dir.join("absent-pairs.toml");
    let o = train(&[
        "--config",
        config.to_str().unwrap(),
        "--steps",
        "1",
        "--pairs-config",
        absent.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("absent-pairs.toml"),
        "the missing pairs configuration is named: {stderr}"
    );
    // Fine-tuning on other grids (`--grids-m`, also `udge`'s): the new file keeps them; a
    // count that does not match the heads is refused, and so are grids without a parent.
    let parent = dir.join("parent.safetensors");
    std::fs::copy(&out, &parent).unwrap();
    let init = ["--init", parent.to_str().unwrap(), "--steps", "1", "--grids-m"];
    let o = train(&[&init[..], &["0.03", "0.06"]].concat());
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let info =
        xtask(&["model-info".as_ref(), "--model".as_ref(), out.as_os_str(), "--json".as_ref()]);
    let report: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(report["grid_sizes_m"], serde_json::json!([0.03, 0.06]), "{report}");
    let o = train(&[&init[..], &["0.03"]].concat());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("1 grids given for a 2-head model"), "{stderr}");
    let o = train(&["--config", config.to_str().unwrap(), "--steps", "1", "--grids-m", "0.03"]);
    assert_eq!(o.status.code(), Some(2), "--grids-m needs --init");
    // A time budget (`udge --minutes`): the run stops by itself, writes its model and exits 0;
    // the fine-tuned file lists its parent's training data.
    let budget = ["--init", parent.to_str().unwrap(), "--steps", "1000000", "--minutes"];
    let o = train(&[&budget[..], &["0.03"]].concat());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("time budget of 0.03 minutes spent"), "{stderr}");
    let info =
        xtask(&["model-info".as_ref(), "--model".as_ref(), out.as_os_str(), "--json".as_ref()]);
    let report: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let steps = report["provenance"]["steps"].as_u64().unwrap();
    assert!((1..1_000_000).contains(&steps), "{report}");
    assert!(report["provenance"]["training_data"][0].as_str().unwrap().contains("procedural"));
    let o = train(&[&budget[..], &["0"]].concat());
    assert_eq!(o.status.code(), Some(2), "a budget of 0 minutes is refused");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `cargo xtask demo`: every pair registered twice (shipped model + TEASER, FPFH beside it,
/// both + ICP) with the robust estimate's own error shown beside the refined one, a picture per
/// registration, and an exit status that follows the FPFH pipeline.
#[test]
fn demo_registers_each_pair_with_the_shipped_model_and_fpfh() {
    let dir = scratch("demo");
    let o = xtask(&["demo".as_ref(), "--out-dir".as_ref(), dir.as_os_str()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\nstderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let pairs = if Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/3dmatch").is_dir()
    {
        vec!["synthetic", "3dmatch-moved-pair"]
    } else {
        vec!["synthetic"]
    };
    for pair in &pairs {
        for (label, stem) in
            [("msvconv + teaser + icp", format!("{pair}-msvconv")), ("fpfh", (*pair).into())]
        {
            let line = stdout
                .lines()
                .find(|l| l.starts_with(&format!("  {pair}, {label}")))
                .unwrap_or_else(|| panic!("{pair} / {label}: {stdout}"));
            assert!(line.contains("(estimator alone "), "no pre-ICP error: {line}");
            assert!(
                dir.join(format!("{stem}.png")).is_file()
                    && dir.join(format!("{stem}_src_aligned.ply")).is_file()
            );
        }
    }
    let n = pairs.len();
    assert!(stdout.contains(&format!("registered: fpfh {n}/{n}, msvconv ")), "{stdout}");
    assert!(stdout.contains("msvconv-general-hist.safetensors"), "the shipped model by default");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The 4×4 transform under `key` of a JSON object, row-major, as written (serde_json
/// round-trips every f64).
fn transform_of(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().clone())
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn assert_same_transform(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), 16, "{what}");
    let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst <= 1e-9, "{what}: transforms differ by {worst}: {a:?} vs {b:?}");
}

/// The redkitchen pair 1 → 0 of ../shared/data, if present.
fn redkitchen() -> Option<(PathBuf, PathBuf)> {
    let dir = msreg_tests::shared_data()?.join("3dmatch/7-scenes-redkitchen");
    Some((dir.join("cloud_bin_1.ply"), dir.join("cloud_bin_0.ply")))
}

/// `register`'s flags for the comparisons below: what the one-call API and `eval` are given.
const REGISTER_FLAGS: [&str; 6] = ["--voxel", "0.025", "--max-points", "5000", "--json", "--seed"];

fn register_redkitchen(src: &Path, tgt: &Path) -> Vec<f64> {
    let mut args: Vec<&std::ffi::OsStr> =
        vec!["register".as_ref(), src.as_os_str(), tgt.as_os_str()];
    args.extend(REGISTER_FLAGS.iter().map(std::ffi::OsStr::new));
    args.push("3".as_ref());
    let o = xtask(&args);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    transform_of(&serde_json::from_slice(&o.stdout).unwrap(), "T_tgt_from_src")
}

#[test]
fn register_and_the_one_call_api_give_the_same_transform_on_redkitchen() {
    let Some((src, tgt)) = redkitchen() else { return };
    let from_cli = register_redkitchen(&src, &tgt);
    let registered = msreg::Registration::builder()
        .voxel_m(0.025)
        .max_match_points(5000)
        .seed(3)
        .build()
        .unwrap()
        .register(&msreg_io::read_cloud(&src).unwrap(), &msreg_io::read_cloud(&tgt).unwrap())
        .unwrap();
    assert!(registered.valid());
    let rows = matrix_rows(&registered.t_tgt_from_src());
    assert_same_transform(&from_cli, &rows.concat(), "register vs msreg::Registration");
}

#[test]
fn register_and_eval_give_the_same_transform_for_the_same_pair_and_flags() {
    let Some((src, tgt)) = redkitchen() else { return };
    let from_register = register_redkitchen(&src, &tgt);
    let dir = scratch("same-as-eval");
    // The ground truth only feeds the metrics, not the transform: the identity will do.
    std::fs::write(dir.join("gt.txt"), "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").unwrap();
    let list = format!("kitchen {} {} gt.txt\n", src.display(), tgt.display());
    std::fs::write(dir.join("pairs.txt"), list).unwrap();
    let (list, out, json) = (dir.join("pairs.txt"), dir.join("out"), dir.join("pairs.jsonl"));
    let args: Vec<&std::ffi::OsStr> = vec![
        "eval".as_ref(),
        "--dataset".as_ref(),
        "pairs".as_ref(),
        "--root".as_ref(),
        dir.as_os_str(),
        "--pairs".as_ref(),
        list.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--json".as_ref(),
        json.as_os_str(),
        "--quiet".as_ref(),
        // register's --voxel, --max-points, --seed and its default ICP.
        "--voxel".as_ref(),
        "0.025".as_ref(),
        "--points".as_ref(),
        "5000".as_ref(),
        "--seed".as_ref(),
        "3".as_ref(),
        "--refine".as_ref(),
    ];
    let o = xtask(&args);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&json).unwrap();
    let line: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    let from_eval = transform_of(&line["result"], "t_tgt_from_src");
    assert_same_transform(&from_register, &from_eval, "register vs eval");
    std::fs::remove_dir_all(&dir).unwrap();
}
