//! `cargo xtask eval`'s engine end to end on a two-pair 3DMatch-style fixture made by the
//! project's own code (two synthetic scan pairs written as PLY, with a gt.log and gt.info
//! written here), then every number of the table recomputed from the per-pair results, and
//! the resume and descriptor-cache paths checked to give the same numbers.

use std::fmt::Write as _;
use std::path::Path;

use msreg::EstimatorKind;
use msreg_bench::datasets::Dataset;
use msreg_bench::eval::plots::{Comparison, Method};
use msreg_bench::eval::{EvalConfig, Shard, merge, run};
use msreg_bench::metrics::{information_error, registration_errors};
use msreg_bench::report::PairResult;
use msreg_bench::report::markdown::row_cells;
use msreg_geometry::synthetic::demo_pair;
use msreg_geometry::transform::{isometry_from_matrix, matrix_rows};
use msreg_io::write_ply;
use msreg_viz::plot::Chart;
use nalgebra::{Isometry3, Matrix4, Matrix6};

/// Writes fragments 0, 1 (demo pair 1) and 2, 4 (demo pair 2) and their gt files; returns the
/// two ground truths `T_i_from_j` and the information matrix of pair (2, 4).
fn write_fixture(scene: &Path) -> (Isometry3<f64>, Isometry3<f64>, Matrix6<f64>) {
    // Σ of pair (2, 4): an identity scaled by 2, so ξᵀΣξ/Σ00 = |ξ|².
    let sigma = Matrix6::identity() * 2.0;
    let gts = write_scene(scene, &[(1, 0, 1), (2, 2, 4)], &sigma);
    (gts[0], gts[1], sigma)
}

/// Writes, for each `(seed, i, j)`, demo pair `seed` as fragments `i` (target) and `j`
/// (source), with gt.log and a gt.info of `sigma` for every pair; returns the ground truths.
fn write_scene(
    scene: &Path,
    pairs: &[(u64, usize, usize)],
    sigma: &Matrix6<f64>,
) -> Vec<Isometry3<f64>> {
    std::fs::create_dir_all(scene).unwrap();
    let mut log = String::new();
    let mut info = String::new();
    let mut gts = Vec::new();
    for &(seed, i, j) in pairs {
        let pair = demo_pair(seed).unwrap();
        write_ply(&scene.join(format!("cloud_bin_{i}.ply")), &pair.tgt).unwrap();
        write_ply(&scene.join(format!("cloud_bin_{j}.ply")), &pair.src).unwrap();
        let _ = writeln!(log, "{i} {j} 5");
        for row in matrix_rows(&pair.t_tgt_from_src) {
            let _ = writeln!(log, "{:.12} {:.12} {:.12} {:.12}", row[0], row[1], row[2], row[3]);
        }
        let _ = writeln!(info, "{i} {j} 5");
        for r in 0..6 {
            let cells: Vec<String> = (0..6).map(|c| sigma[(r, c)].to_string()).collect();
            let _ = writeln!(info, "{}", cells.join("\t"));
        }
        gts.push(pair.t_tgt_from_src);
    }
    std::fs::write(scene.join("gt.log"), log).unwrap();
    std::fs::write(scene.join("gt.info"), info).unwrap();
    gts
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len().is_multiple_of(2) { 0.5 * (v[m - 1] + v[m]) } else { v[m] }
}

fn estimate(r: &PairResult) -> Isometry3<f64> {
    let m = Matrix4::from_fn(|i, j| r.t_tgt_from_src[i][j]);
    isometry_from_matrix(&m).unwrap()
}

#[test]
fn eval_on_a_two_pair_fixture_checks_every_number() {
    let root = std::env::temp_dir().join(format!("msreg-e2e-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("synthetic-rooms");
    let (gt_a, gt_b, sigma) = write_fixture(&scene);
    let out = root.join("out");
    let mut config = EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Ransac, &out);
    // The fixture's scans are stored in their sensor frames, where normals towards the
    // origin face the sensor exactly; the frame-independent default misorients 3–26 % of
    // them on these synthetic rooms and RANSAC misses some pairs without ICP (MODELS.md,
    // RESULTS.md "FPFH's normal orientation"). This test checks the engine's numbers.
    config.normals_towards = msreg::NormalsTowards::Origin;
    let report = run(&config).unwrap();
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    assert_eq!((report.results.len(), report.resumed), (2, 0));
    println!("{}", report.markdown);

    // Per pair: the identities of the pairs and each metric against the ground truth.
    let [a, b] = &report.results[..] else { panic!("two results") };
    assert_eq!(
        (a.pair_id.as_str(), a.src.as_str(), a.tgt.as_str(), a.consecutive),
        ("0_1", "1", "0", true)
    );
    assert_eq!(
        (b.pair_id.as_str(), b.src.as_str(), b.tgt.as_str(), b.consecutive),
        ("2_4", "4", "2", false)
    );
    for (r, gt) in [(a, &gt_a), (b, &gt_b)] {
        let e = registration_errors(&estimate(r), gt, &config.thresholds);
        assert!((e.rre_deg - r.rre_deg).abs() < 1e-6 && (e.rte_m - r.rte_m).abs() < 1e-9);
        assert_eq!(e.success, r.success);
        // The synthetic pairs are easy: FPFH + RANSAC registers both.
        assert!(r.valid && r.success, "{r:?}");
        // The estimator ran on exactly the FMR matches (same subsets, same mutual test).
        assert_eq!(r.fmr_matches, r.n_correspondences);
        assert!((r.inlier_ratio - r.fmr_inliers as f64 / r.fmr_matches as f64).abs() < 1e-15);
        // FPFH on the repetitive synthetic rooms finds few correct matches (a few per cent),
        // still enough for RANSAC.
        assert!(r.inlier_ratio > 0.0 && r.fmr_inliers > 10, "{r:?}");
        assert!(r.sre.is_finite() && r.sre < 0.2, "{}", r.sre);
        assert!(!r.cached_descriptors);
    }
    // RR: consecutive pair (0, 1) is left out; (2, 4) is judged under Σ.
    assert!(a.rr_error.is_none());
    let rr_b = information_error(&estimate(b), &gt_b, &sigma).unwrap();
    assert!((b.rr_error.unwrap() - rr_b).abs() < 1e-12);

    // Every cell of the table, recomputed from the per-pair results.
    let summary = report.summary.as_ref().unwrap();
    let rs = [a, b];
    let fmr = rs.iter().filter(|r| r.inlier_ratio > 0.05).count() as f64 / 2.0;
    let success = rs.iter().filter(|r| r.success).count() as f64 / 2.0;
    let rr_ok = usize::from(rr_b <= 0.04);
    let expected = [
        "synthetic-rooms".to_owned(),
        "2".into(),
        "0".into(),
        format!("{fmr:.3}"),
        format!("{:.3}", (a.inlier_ratio + b.inlier_ratio) / 2.0),
        format!("{:.4}", median(vec![a.sre, b.sre])),
        format!("{success:.3}"),
        format!("{:.2}", median(vec![a.rre_deg, b.rre_deg])),
        format!("{:.3}", median(vec![a.rte_m, b.rte_m])),
        format!("{:.3} ({rr_ok}/1)", rr_ok as f64),
        format!("{:.2}", (a.times.total_s + b.times.total_s) / 2.0),
    ];
    assert_eq!(summary.scenes.len(), 1);
    let cells = row_cells(&summary.scenes[0]);
    assert_eq!(cells, expected);
    // One scene: the pooled row and the mean of scenes carry the same numbers.
    assert_eq!(row_cells(&summary.all_pairs)[1..], expected[1..]);
    let mean = row_cells(&summary.mean_of_scenes);
    assert_eq!(mean[1..9], expected[1..9]);
    assert_eq!(mean[9], format!("{:.3}", rr_ok as f64));
    assert!(
        report.markdown.contains(&format!("| {} |", expected.join(" | "))),
        "{}",
        report.markdown
    );
    // The FMR curve: at τ2 = 0 both pairs count, above the larger ratio none does.
    let curve = &summary.fmr_curve;
    assert_eq!((curve[0].tau2, curve[0].over_pairs), (0.0, 1.0));
    let max_ratio = a.inlier_ratio.max(b.inlier_ratio);
    for p in curve {
        let n = rs.iter().filter(|r| r.inlier_ratio > p.tau2).count() as f64 / 2.0;
        assert_eq!((p.over_pairs, p.over_scenes), (n, n), "τ2 = {}", p.tau2);
        if p.tau2 >= max_ratio {
            assert_eq!(p.over_pairs, 0.0);
        }
    }
    let methods = vec![Method { label: "fpfh-ransac".into(), results: report.results.clone() }];
    let charts = Comparison::new(methods, &report.summary_config).unwrap().charts("demo").unwrap();
    let names: Vec<&str> = charts.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["fmr", "success", "inliers"]);
    match &charts[0].1 {
        Chart::Lines(c) => {
            let expected: Vec<(f64, f64)> = curve.iter().map(|p| (p.tau2, p.over_pairs)).collect();
            assert_eq!(c.curves[0].points, expected, "the FMR chart plots the summary's curve");
        }
        Chart::Bars(_) => panic!("the FMR chart is a line chart"),
    }
    match &charts[1].1 {
        Chart::Bars(c) => {
            assert_eq!(c.categories, [summary.scenes[0].label.clone(), "all pairs".into()]);
            let rate = Some(summary.all_pairs.success_rate);
            assert_eq!(c.series[0].values, [rate, rate]);
        }
        Chart::Lines(_) => panic!("the success chart is a bar chart"),
    }
    for (_, chart) in &charts {
        assert!(chart.to_svg().unwrap().contains(">fpfh-ransac</text>"));
    }
    let lines = std::fs::read_to_string(&config.json_path).unwrap();
    assert_eq!(lines.lines().count(), 2);

    // Re-running resumes: nothing is recomputed and the table is the same.
    let again = run(&config).unwrap();
    assert_eq!((again.resumed, again.results.len()), (2, 2));
    assert_eq!(again.markdown, report.markdown);
    assert_eq!(std::fs::read_to_string(&config.json_path).unwrap().lines().count(), 2);

    // Without the results but with the descriptor cache: every metric is the same.
    std::fs::remove_file(&config.json_path).unwrap();
    let cached = run(&config).unwrap();
    for (c, r) in cached.results.iter().zip(&report.results) {
        assert!(c.cached_descriptors);
        assert_eq!(
            (c.fmr_matches, c.fmr_inliers, c.n_inliers),
            (r.fmr_matches, r.fmr_inliers, r.n_inliers)
        );
        assert_eq!(
            (c.rre_deg, c.rte_m, c.sre, c.rr_error),
            (r.rre_deg, r.rte_m, r.sre, r.rr_error)
        );
        assert_eq!(c.times.describe_s, 0.0);
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// The held-out check and the robustness harness through the engine: a split that puts a
/// fragment outside `test` refuses the run before any pair is evaluated, one that holds every
/// fragment out lets it through and says so; a perturbed run (each source turned by a
/// uniformly random rotation about its centroid) is scored against the turned ground truth.
#[test]
fn eval_refuses_pairs_outside_the_split_and_scores_perturbed_pairs() {
    use msreg::NormalsTowards;
    use msreg_bench::perturb::Perturbation;
    use msreg_bench::splits::Split;

    let root = std::env::temp_dir().join(format!("msreg-e2e-split-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("synthetic-rooms");
    write_fixture(&scene);
    let out = root.join("out");
    let mut config = EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Ransac, &out);
    config.normals_towards = NormalsTowards::Centroid;

    let split_text = |test: &str, validation: &str| {
        format!("name = \"t\"\ntest = [{test}]\nvalidation = [{validation}]\n")
    };
    let leaky = split_text(
        r#""synthetic-rooms/cloud_bin_0.ply", "synthetic-rooms/cloud_bin_1.ply""#,
        r#""synthetic-rooms/cloud_bin_[24].ply""#,
    );
    config.split = Some(Split::from_toml(&leaky, Path::new("t.toml"), &root).unwrap());
    let err = run(&config).unwrap_err().to_string();
    assert!(err.contains("1 of 2 pairs are not held out"), "{err}");
    assert!(err.contains("synthetic-rooms/2_4") && err.contains("`validation`"), "{err}");
    assert!(!config.json_path.exists(), "nothing was evaluated");

    let held_out = split_text(r#""synthetic-rooms/*.ply""#, "");
    config.split = Some(Split::from_toml(&held_out, Path::new("t.toml"), &root).unwrap());
    config.perturbations = vec![Perturbation::RandomRotation];
    let report = run(&config).unwrap();
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    assert!(report.markdown.contains("Every pair is held out under split t."));
    assert!(report.markdown.contains("perturbed: so3"));
    for r in &report.results {
        assert!(!r.seen_in_training);
        // Success is measured against the ground truth composed with the turn: with the
        // dataset's own ground truth the turned source would be tens of degrees off.
        assert!(r.valid && r.success, "{r:?}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// `result` without what differs between two runs of the same pair: stage times and whether
/// the descriptors came from the cache.
fn timeless(result: &PairResult) -> PairResult {
    PairResult { times: Default::default(), cached_descriptors: false, ..result.clone() }
}

#[test]
fn three_shards_merged_equal_the_unsharded_run_pair_for_pair() {
    let root = std::env::temp_dir().join(format!("msreg-e2e-shards-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("rooms");
    let pairs = [(1, 0, 1), (2, 2, 3), (3, 4, 5), (4, 6, 7)];
    write_scene(&scene, &pairs, &Matrix6::identity());
    let config_in = |dir: &str| {
        let out = root.join(dir);
        let mut c = EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Ransac, &out);
        c.normals_towards = msreg::NormalsTowards::Origin;
        c
    };
    let whole = run(&config_in("whole")).unwrap();
    assert_eq!(whole.results.len(), 4, "{:?}", whole.failed);

    let mut files = Vec::new();
    for index in 0..3 {
        // Each shard on its own "machine": its own cache and results file.
        let mut c = config_in(&format!("shard-{index}"));
        c.shard = Some(Shard::new(index, 3).unwrap());
        let part = run(&c).unwrap();
        // Positions 0 and 3 go to shard 0, 1 to shard 1, 2 to shard 2.
        assert_eq!(part.results.len(), if index == 0 { 2 } else { 1 }, "shard {index}");
        files.push(c.json_path.clone());
    }
    let merged_config = config_in("merged");
    let merged = merge(&merged_config, &files).unwrap();
    assert!(merged.failed.is_empty(), "{:?}", merged.failed);
    assert_eq!(merged.results.len(), whole.results.len());
    for (a, b) in merged.results.iter().zip(&whole.results) {
        assert_eq!(timeless(a), timeless(b), "pair {}", a.pair_id);
    }
    // The merged results file is the unsharded run's, line for line (times aside), so a
    // later unsharded run resumes from it, and the tables agree.
    let lines = std::fs::read_to_string(&merged_config.json_path).unwrap();
    assert_eq!(lines.lines().count(), 4);
    let resumed = run(&merged_config).unwrap();
    assert_eq!(resumed.resumed, 4);
    // The metric table agrees but for its last column (time per pair) and the stage-time
    // table under it.
    let metrics = |md: &str| -> Vec<String> {
        md.lines()
            .filter(|l| l.starts_with('|'))
            .take_while(|l| !l.starts_with("| load"))
            .map(|row| row.rsplitn(3, '|').nth(2).unwrap_or_default().to_owned())
            .collect()
    };
    assert_eq!(metrics(&merged.markdown).len(), 5, "{}", merged.markdown);
    assert_eq!(metrics(&merged.markdown), metrics(&whole.markdown));

    // A shard file of another run is refused, not silently merged.
    let mut other = config_in("merged");
    other.seed = 99;
    assert!(merge(&other, &files).unwrap_err().to_string().contains("no result of this run"));
    // The same pair in two files (two partitions mixed) is refused.
    let twice = merge(&merged_config, &[files[0].clone(), files[0].clone()]).unwrap_err();
    assert!(twice.to_string().contains("two shard files"), "{twice}");
    // Merging again replaces this run's lines and keeps another run's.
    let other_line = r#"{"run":"another run","result":null}"#;
    let mut text = std::fs::read_to_string(&merged_config.json_path).unwrap();
    text = format!("{other_line}\n{text}");
    std::fs::write(&merged_config.json_path, text).unwrap();
    merge(&merged_config, &files).unwrap();
    let text = std::fs::read_to_string(&merged_config.json_path).unwrap();
    assert_eq!(text.lines().count(), 5, "{text}");
    assert_eq!(text.lines().next(), Some(other_line));
    // A missing shard leaves its pairs failed.
    let partial = merge(&merged_config, &files[..2]).unwrap();
    assert_eq!(partial.failed.len(), 1);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn verified_hypotheses_are_scored_against_the_ground_truth() {
    let root = std::env::temp_dir().join(format!("msreg-e2e-verified-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("rooms");
    write_fixture(&scene);
    let config_in = |dir: &str, verify: Option<usize>| {
        let mut c =
            EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Sc2, &root.join(dir));
        c.normals_towards = msreg::NormalsTowards::Origin;
        c.refine = true;
        c.verify = verify;
        c
    };
    let unverified = run(&config_in("plain", None)).unwrap();
    let config = config_in("verified", Some(3));
    let verified = run(&config).unwrap();
    assert_eq!(verified.results.len(), 2, "{:?}", verified.failed);
    for (plain, r) in unverified.results.iter().zip(&verified.results) {
        assert!(plain.verified.is_empty(), "no verification, no candidates");
        // The estimator's input inliers: some, and no more than its input.
        let input_inliers = r.n_correspondence_inliers.unwrap();
        assert!(input_inliers > 0 && input_inliers <= r.n_correspondences, "{r:?}");
        assert!(!r.verified.is_empty() && r.verified.len() <= 3, "{}", r.verified.len());
        let chosen: Vec<_> = r.verified.iter().filter(|c| c.chosen).collect();
        assert_eq!(chosen.len(), 1, "exactly one chosen: {:?}", r.verified);
        // The chosen one is the pair's answer, so its errors are the pair's.
        assert!((chosen[0].rre_deg - r.rre_deg).abs() < 1e-12);
        assert!((chosen[0].rte_m - r.rte_m).abs() < 1e-12);
        assert_eq!(chosen[0].success, r.success);
        for c in &r.verified {
            let within = c.rre_deg < config.thresholds.rotation_deg
                && c.rte_m < config.thresholds.translation_m;
            assert_eq!(c.success, within, "{c:?}");
            // A candidate that registers holds input inliers within two voxels after ICP.
            if c.success {
                assert!(c.matches_within_2_voxels > 0, "{c:?}");
            }
            assert!(c.fitness > 0.0 && c.fitness <= 1.0 && c.inlier_rmse_m >= 0.0, "{c:?}");
        }
        // Fitness picks among them: none refined to a higher fitness than the chosen.
        let best = r.verified.iter().map(|c| c.fitness).fold(0.0, f64::max);
        assert_eq!(chosen[0].fitness, best);
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn free_space_verification_chooses_by_the_sensors_and_records_their_counts() {
    let root = std::env::temp_dir().join(format!("msreg-e2e-free-space-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("rooms");
    write_fixture(&scene);
    let config_in = |dir: &str, free_space: bool| {
        let mut c =
            EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Sc2, &root.join(dir));
        c.normals_towards = msreg::NormalsTowards::Origin;
        c.refine = true;
        c.verify = Some(5);
        c.free_space = free_space;
        c
    };
    assert_ne!(config_in("a", true).fingerprint(), config_in("a", false).fingerprint());
    let by_fitness = run(&config_in("fitness", false)).unwrap();
    assert!(
        by_fitness.results.iter().flat_map(|r| &r.verified).all(|c| c.free_space_seen.is_none())
    );
    let report = run(&config_in("free-space", true)).unwrap();
    assert_eq!(report.results.len(), 2, "{:?}", report.failed);
    let fraction = |c: &msreg_bench::report::VerifiedCandidate| {
        c.in_free_space.unwrap() as f64 / c.free_space_seen.unwrap().max(1) as f64
    };
    for r in &report.results {
        assert!(!r.verified.is_empty());
        for c in &r.verified {
            // 3DMatch fragments are in their sensors' frames: every candidate is checked.
            assert!(c.free_space_seen.unwrap() > 0, "{c:?}");
            assert!(c.in_free_space.unwrap() <= c.free_space_seen.unwrap(), "{c:?}");
        }
        let chosen = r.verified.iter().find(|c| c.chosen).unwrap();
        let admitted: Vec<_> = r.verified.iter().filter(|c| fraction(c) <= 0.05).collect();
        if admitted.is_empty() {
            let lowest = r.verified.iter().map(fraction).fold(f64::INFINITY, f64::min);
            assert_eq!(fraction(chosen), lowest);
        } else {
            let most = admitted.iter().map(|c| c.matches_within_voxel).max().unwrap();
            assert!(fraction(chosen) <= 0.05 && chosen.matches_within_voxel == most, "{r:?}");
        }
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn eval_runs_sc2_with_the_overrides_given_and_keys_resume_on_them() {
    let root = std::env::temp_dir().join(format!("msreg-e2e-sc2-flags-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let scene = root.join("rooms");
    write_fixture(&scene);
    let config_in = |dir: &str, consensus_size: Option<usize>| {
        let mut c =
            EvalConfig::paper(Dataset::ThreeDMatch, &scene, EstimatorKind::Sc2, &root.join(dir));
        c.normals_towards = msreg::NormalsTowards::Origin;
        c.sc2.consensus_size = consensus_size;
        c
    };
    let plain = config_in("plain", None);
    assert!(!plain.fingerprint().contains("sc2="), "no overrides, the old resume key");
    assert_ne!(config_in("plain", Some(30)).fingerprint(), plain.fingerprint());
    // An invalid override reaches SC²-PCR's own check: every pair fails, naming the field.
    let report = run(&config_in("bad", Some(2))).unwrap();
    assert!(report.results.is_empty());
    assert_eq!(report.failed.len(), 2, "{:?}", report.failed);
    assert!(report.failed.iter().all(|f| format!("{f:?}").contains("consensus_size")));
    let report = run(&config_in("ok", Some(30))).unwrap();
    assert_eq!(report.results.len(), 2, "{:?}", report.failed);
    std::fs::remove_dir_all(&root).unwrap();
}
