//! TEASER's timing table against TEASER++'s figures in `shared/ANCHORS.md`: N correspondences
//! in a 3 m cube (σ = 1 cm; outliers uniform in the moved cube), the paper's parameters
//! (noise bound 0.1 m, cbar2 1, known scale, GNC-TLS 1.4 / 100 / 1e-12, exact max clique with
//! a 30 s limit), on 1 and 2 threads (`rayon::ThreadPoolBuilder::install`).
//!
//! Printed, not asserted on time (machines vary); success is asserted. By default a reduced
//! table (N = 1000 at 95 %); `RUN_SLOW_TESTS=1` prints N ∈ {1000, 2000, 5000} ×
//! outliers ∈ {0.9, 0.95, 0.99} and the heuristic mode; with `MSREG_DENSE=1` as well, the
//! 1 m cube (exact search limited to 5 s at N = 5000). For figures worth
//! quoting, run it in release:
//!
//! ```sh
//! RUN_SLOW_TESTS=1 cargo test --release -p msreg-robust --test it timing -- --nocapture --test-threads 1
//! ```

use std::time::{Duration, Instant};

use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_robust::testkit::{SyntheticMatchesConfig, synthetic_matches};
use msreg_robust::{MaxCliqueMode, Teaser, TeaserConfig, TeaserOutcome};

fn slow() -> bool {
    std::env::var("RUN_SLOW_TESTS").is_ok_and(|v| v == "1")
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

struct Row {
    outcome: TeaserOutcome,
    median: Duration,
    rotation_deg: f64,
    translation_m: f64,
    inliers: usize,
}

fn measure(
    config: &TeaserConfig,
    n: usize,
    ratio: f64,
    cube_side_m: f64,
    threads: usize,
    seed: u64,
) -> Row {
    let problem = synthetic_matches(&SyntheticMatchesConfig {
        cube_side_m,
        ..SyntheticMatchesConfig::cube(n, ratio, seed)
    })
    .unwrap();
    let teaser = Teaser::new(config.clone()).unwrap();
    let repeats = 3;
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats {
        let (outcome, elapsed) = in_pool(threads, || {
            let start = Instant::now();
            let outcome = teaser.run(&problem.matches).unwrap();
            (outcome, start.elapsed())
        });
        times.push(elapsed);
        last = Some(outcome);
        // A run that hits the clique time limit is not repeated.
        if last.as_ref().is_some_and(|o| o.clique_timed_out) {
            break;
        }
    }
    times.sort();
    let outcome = last.unwrap();
    let t = &outcome.estimate.t_tgt_from_src;
    Row {
        rotation_deg: rotation_error_deg(t, &problem.t_tgt_from_src),
        translation_m: translation_error_m(t, &problem.t_tgt_from_src),
        inliers: problem.inliers.len(),
        median: times[times.len() / 2],
        outcome,
    }
}

fn print_row(label: &str, n: usize, ratio: f64, threads: usize, row: &Row) {
    let o = &row.outcome;
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let success = o.estimate.valid && row.rotation_deg < 2.0 && row.translation_m < 0.05;
    println!(
        "| {label} | {n} | {ratio:.2} | {threads} | {:.1} ms | {} | {} / {} | {:.3}° | {:.2} cm | \
         graph {:.1}, clique {:.1}, rest {:.1} ms{} |",
        ms(row.median),
        if success { "yes" } else { "no" },
        o.estimate.stages[0].inliers.len(),
        row.inliers,
        row.rotation_deg,
        row.translation_m * 100.0,
        ms(o.timings.graph),
        ms(o.timings.max_clique),
        ms(o.timings.rotation + o.timings.translation),
        if o.clique_timed_out { ", clique timed out" } else { "" },
    );
}

#[test]
fn timing() {
    let exact = TeaserConfig { max_clique_time_limit_s: 30.0, ..TeaserConfig::paper_3dmatch() };
    let heuristic = TeaserConfig { max_clique: MaxCliqueMode::Heuristic, ..exact.clone() };
    println!(
        "| mode | N | outliers | threads | median | success | clique / inliers | rot. err | \
         trans. err | stages (last run) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (sizes, ratios): (&[usize], &[f64]) =
        if slow() { (&[1000, 2000, 5000], &[0.9, 0.95, 0.99]) } else { (&[1000], &[0.95]) };
    for &n in sizes {
        for &ratio in ratios {
            for threads in [1, 2] {
                let row = measure(&exact, n, ratio, 3.0, threads, 7);
                print_row("3 m, exact", n, ratio, threads, &row);
                assert!(row.outcome.estimate.valid && row.rotation_deg < 2.0, "N {n}, {ratio}");
                assert!(row.outcome.clique_proven_maximum);
            }
        }
    }
    if !slow() {
        return;
    }
    for &n in &[1000, 5000] {
        for &ratio in &[0.9, 0.95, 0.99] {
            for threads in [1, 2] {
                print_row(
                    "3 m, heuristic",
                    n,
                    ratio,
                    threads,
                    &measure(&heuristic, n, ratio, 3.0, threads, 7),
                );
            }
        }
    }
    // The dense 1 m cube (graph density ≈ 0.43) takes longer: only with MSREG_DENSE=1 too.
    if std::env::var("MSREG_DENSE").is_err() {
        return;
    }
    for &(n, limit) in &[(1000, 30.0), (5000, 5.0)] {
        let config = TeaserConfig { max_clique_time_limit_s: limit, ..exact.clone() };
        for &ratio in &[0.9, 0.95, 0.99] {
            for threads in [1, 2] {
                print_row(
                    "1 m, exact",
                    n,
                    ratio,
                    threads,
                    &measure(&config, n, ratio, 1.0, threads, 7),
                );
            }
        }
    }
}

/// SC²-PCR's time beside TEASER's table: the same problems, the compatibility and inlier
/// distances at TEASER's noise bound (0.1 m). Printed, success asserted; N = 1000 at 95 % by
/// default, {1000, 5000} × {0.95, 0.99} with `RUN_SLOW_TESTS=1`.
#[test]
fn sc2_timing_table() {
    use msreg_robust::{Sc2, Sc2Config};
    let sc2 = Sc2::new(Sc2Config {
        compatibility_m: 0.1,
        inlier_distance_m: 0.1,
        ..Sc2Config::paper_3dmatch()
    })
    .unwrap();
    compatibility_timing_table("sc2", &sc2);
}

/// MAC's time on the same problems as SC²-PCR's (issue #22: 5000 correspondences in ≤ 1 s
/// on 2 threads, the same estimate on 1 and 2 threads).
#[test]
fn mac_timing_table() {
    use msreg_robust::{Mac, MacConfig};
    let mac = Mac::new(MacConfig {
        compatibility_m: 0.1,
        inlier_distance_m: 0.1,
        ..MacConfig::paper_3dmatch()
    })
    .unwrap();
    compatibility_timing_table("mac", &mac);
}

/// Times `estimator` (median of 3) on 1 and 2 threads, prints a row per case, asserts
/// success and that both thread counts give the same estimate.
fn compatibility_timing_table<E>(label: &str, estimator: &E)
where
    E: msreg_geometry::ports::RobustEstimator + Sync,
    E::Error: std::fmt::Debug,
{
    let cases: &[(usize, f64)] = if slow() {
        &[(1000, 0.95), (1000, 0.99), (5000, 0.95), (5000, 0.99)]
    } else {
        &[(1000, 0.95)]
    };
    for &(n, ratio) in cases {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(n, ratio, 7)).unwrap();
        let mut per_threads = Vec::new();
        for threads in [1, 2] {
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..3 {
                let (estimate, elapsed) = in_pool(threads, || {
                    let start = Instant::now();
                    let e = estimator.estimate(&problem.matches).unwrap();
                    (e, start.elapsed())
                });
                times.push(elapsed);
                last = Some(estimate);
            }
            times.sort();
            let estimate = last.unwrap();
            let rotation = rotation_error_deg(&estimate.t_tgt_from_src, &problem.t_tgt_from_src);
            let translation =
                translation_error_m(&estimate.t_tgt_from_src, &problem.t_tgt_from_src);
            println!(
                "{label} N={n} outliers={ratio} threads={threads}: {:.1} ms, {} inliers ({} true), {rotation:.2}°, {translation:.3} m",
                times[1].as_secs_f64() * 1e3,
                estimate.inliers.len(),
                problem.inliers.len()
            );
            assert!(estimate.valid && rotation < 2.0 && translation < 0.05, "N={n} {ratio}");
            per_threads.push(estimate);
        }
        assert_eq!(per_threads[0], per_threads[1], "{label} N={n}: 1 and 2 threads differ");
    }
}
