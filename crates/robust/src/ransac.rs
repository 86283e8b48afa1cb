//! RANSAC over putative correspondences, after Open3D's
//! `RegistrationRANSACBasedOnCorrespondence` (SPEC §5.1), parallel and reproducible.
//!
//! ## Algorithm
//! Each iteration draws [`RansacConfig::sample_size`] correspondences, rejects the sample with
//! the cheap edge-length checker, fits a transform to it by [`crate::kabsch()`], rejects it with
//! the distance checker, and only then validates it against every correspondence: fitness =
//! `#{k : ‖T s_k − t_k‖² < d_max²} / #corr`, with the RMSE of those inliers. A hypothesis is
//! better if its fitness is higher, or equal with a lower RMSE. The run stops after
//! `ceil(log(1 − confidence) / log(1 − fitness^n))` iterations (`n` = sample size) or at
//! [`RansacConfig::max_iterations`].
//!
//! ## Departures from Open3D
//! - A sample is drawn **without replacement** (Open3D draws with replacement): a repeated
//!   correspondence makes a 3-sample degenerate and a 4-sample a weaker 3-sample, wasting the
//!   iteration.
//! - After the loop, the transform is **re-estimated by Kabsch on all inliers** of the best
//!   hypothesis and its inliers recomputed; the refit is kept unless it has fewer inliers. A
//!   minimal sample carries the noise of 3–4 points, the refit averages it over all inliers.
//! - Iterations run in batches of [`BATCH_ITERATIONS`], so the stopping rule is checked once per
//!   batch and up to one batch more than Open3D's count can run.
//!
//! ## Reproducibility
//! Iteration `i` belongs to chunk `i / CHUNK_ITERATIONS`, and each chunk draws from its own
//! `ChaCha8Rng` seeded with [`RansacConfig::seed`] on stream `chunk index`. Chunks run in
//! parallel (rayon) but keep no shared state, and their results are reduced in chunk order with
//! ties going to the earlier iteration. The result therefore depends on the seed and the data
//! only, not on the number of threads or on scheduling.

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator, StageInliers};
use nalgebra::{Isometry3, Point3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::kabsch::fit_unchecked;

/// Iterations between two evaluations of the stopping rule.
pub const BATCH_ITERATIONS: usize = 1024;

/// Iterations drawn from one random stream (the unit of parallel work). Part of the
/// reproducibility contract: changing it changes which samples a seed draws.
pub const CHUNK_ITERATIONS: usize = 64;

// A batch is a whole number of chunks, so chunk boundaries never depend on the batch layout.
const _: () = assert!(BATCH_ITERATIONS.is_multiple_of(CHUNK_ITERATIONS));

/// Fewest inliers for [`Estimate::valid`]: a rigid transform needs three non-collinear points,
/// so fewer inliers cannot support one.
pub const MIN_VALID_INLIERS: usize = 3;

/// Configuration of [`Ransac`]. Build one from a preset and adjust fields with struct-update
/// syntax: `RansacConfig { seed: 7, ..RansacConfig::open3d(0.05) }`.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacConfig {
    /// A correspondence is an inlier of `T` when `‖T s − t‖ < max_correspondence_distance_m`,
    /// metres. Positive and finite.
    pub max_correspondence_distance_m: f64,
    /// Correspondences per minimal sample (Open3D's `ransac_n`), at least 3.
    pub sample_size: usize,
    /// Edge-length checker: reject a sample if, for two of its correspondences `a`, `b`,
    /// `‖s_a − s_b‖ < ratio · ‖t_a − t_b‖` or the reverse. In `(0, 1]`; `None` disables it.
    pub edge_length_ratio: Option<f64>,
    /// Distance checker: reject a hypothesis if a sampled correspondence lies farther than this
    /// from its target after the transform, metres. Positive and finite; `None` disables it.
    pub distance_check_m: Option<f64>,
    /// Upper bound on the iterations (samples drawn), at least 1.
    pub max_iterations: usize,
    /// Probability, in `[0, 1]`, of having drawn at least one all-inlier sample at which the
    /// run stops early. 1 disables early exit (Open3D clamps to `[0, 1]`; this rejects values
    /// outside).
    pub confidence: f64,
    /// Seed of the sampling; the same seed and data give the same result on any thread count.
    pub seed: u64,
}

impl RansacConfig {
    /// Open3D's documented API defaults (≥ PR #2636): `ransac_n = 3`, no checkers,
    /// `RANSACConvergenceCriteria(100000, 0.999)`, seed 0.
    pub fn open3d(max_correspondence_distance_m: f64) -> Self {
        Self {
            max_correspondence_distance_m,
            sample_size: 3,
            edge_length_ratio: None,
            distance_check_m: None,
            max_iterations: 100_000,
            confidence: 0.999,
            seed: 0,
        }
    }

    /// FCGF's benchmark settings (`benchmark_util.py::run_ransac`, SPEC §5.1): distance and
    /// distance checker `1.5 · voxel_size_m`, `ransac_n = 4`, edge-length checker 0.9,
    /// 4 000 000 iterations, seed 0, but with confidence 0.999 where FCGF's `500` is clamped
    /// by Open3D to 1 (no early exit).
    pub fn fcgf(voxel_size_m: f64) -> Self {
        let distance_m = 1.5 * voxel_size_m;
        Self {
            max_correspondence_distance_m: distance_m,
            sample_size: 4,
            edge_length_ratio: Some(0.9),
            distance_check_m: Some(distance_m),
            max_iterations: 4_000_000,
            confidence: 0.999,
            seed: 0,
        }
    }

    /// The MS-SVConv demo notebook's settings (SPEC §5.1): distance and distance checker
    /// 0.1 m, `ransac_n = 4`, edge-length checker 0.9, 4 000 000 iterations, seed 0, with
    /// confidence 0.999 for the same reason as [`RansacConfig::fcgf`].
    pub fn ms_svconv_demo() -> Self {
        Self {
            max_correspondence_distance_m: 0.1,
            sample_size: 4,
            edge_length_ratio: Some(0.9),
            distance_check_m: Some(0.1),
            max_iterations: 4_000_000,
            confidence: 0.999,
            seed: 0,
        }
    }

    /// Checks every field against the range its documentation states.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let invalid = |name: &'static str, value: String, reason: &'static str| {
            Err(Error::InvalidConfig { name, value, reason })
        };
        let d = self.max_correspondence_distance_m;
        if !(d.is_finite() && d > 0.0) {
            return invalid(
                "RansacConfig::max_correspondence_distance_m",
                d.to_string(),
                "must be positive and finite",
            );
        }
        if self.sample_size < 3 {
            return invalid(
                "RansacConfig::sample_size",
                self.sample_size.to_string(),
                "a rigid transform needs at least 3 correspondences",
            );
        }
        if let Some(r) = self.edge_length_ratio
            && !(r.is_finite() && r > 0.0 && r <= 1.0)
        {
            return invalid("RansacConfig::edge_length_ratio", r.to_string(), "must be in (0, 1]");
        }
        if let Some(c) = self.distance_check_m
            && !(c.is_finite() && c > 0.0)
        {
            return invalid(
                "RansacConfig::distance_check_m",
                c.to_string(),
                "must be positive and finite",
            );
        }
        if self.max_iterations == 0 {
            return invalid("RansacConfig::max_iterations", "0".into(), "must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.confidence) {
            return invalid(
                "RansacConfig::confidence",
                self.confidence.to_string(),
                "must be in [0, 1]",
            );
        }
        Ok(())
    }
}

/// What a RANSAC run found, with the bookkeeping [`Estimate`] has no room for.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacOutcome {
    /// The estimate, as [`RobustEstimator::estimate`] returns it.
    pub estimate: Estimate,
    /// Iterations (samples drawn) run before stopping.
    pub iterations: usize,
    /// Hypotheses that passed both checkers and were validated against all correspondences.
    pub hypotheses_validated: usize,
    /// Fraction of the correspondences that are inliers of the returned transform.
    pub fitness: f64,
    /// RMS residual of those inliers, metres (0 without inliers).
    pub inlier_rmse_m: f64,
    /// Whether the final Kabsch refit on all inliers replaced the best sampled hypothesis.
    pub refit_kept: bool,
}

/// Feature-matching RANSAC, implementing [`RobustEstimator`] under the name `"ransac"`. See the
/// [module documentation](self) for the algorithm and its reproducibility.
#[derive(Debug, Clone, PartialEq)]
pub struct Ransac {
    config: RansacConfig,
}

impl Ransac {
    /// A RANSAC estimator with a validated configuration.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`RansacConfig::validate`] reports it.
    pub fn new(config: RansacConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &RansacConfig {
        &self.config
    }

    /// Runs RANSAC on `matches` and reports the estimate with its statistics.
    ///
    /// [`Estimate::valid`] is true iff some hypothesis survived the checkers and the returned
    /// transform has at least [`MIN_VALID_INLIERS`] inliers. Without any surviving hypothesis
    /// (all samples degenerate or rejected) the transform is the identity.
    ///
    /// # Errors
    /// [`Error::TooFewCorrespondences`] for fewer matches than the sample size (finite
    /// coordinates and `u32` indices are `MatchedPoints`' own invariants).
    pub fn run(&self, matches: &MatchedPoints) -> Result<RansacOutcome> {
        let config = &self.config;
        crate::error::check_matches("Ransac::estimate", matches, config.sample_size)?;
        let n = matches.len();

        let problem = Problem {
            src: matches.src(),
            tgt: matches.tgt(),
            columns: Columns::new(matches.src(), matches.tgt()),
            threshold_sq: config.max_correspondence_distance_m.powi(2),
            config,
        };

        let mut best: Option<Hypothesis> = None;
        let mut validated = 0;
        let mut done = 0;
        let mut required = config.max_iterations;
        while done < required {
            let batch = BATCH_ITERATIONS.min(config.max_iterations - done);
            let first_chunk = done / CHUNK_ITERATIONS;
            let chunks = batch.div_ceil(CHUNK_ITERATIONS);
            let results: Vec<ChunkResult> = (0..chunks)
                .into_par_iter()
                .map(|c| {
                    let start = c * CHUNK_ITERATIONS;
                    let len = CHUNK_ITERATIONS.min(batch - start);
                    problem.run_chunk((first_chunk + c) as u64, len)
                })
                .collect();
            // In chunk order, strictly better only: ties go to the earlier iteration whatever
            // the thread count.
            for result in results {
                validated += result.validated;
                if let Some(h) = result.best
                    && best.as_ref().is_none_or(|b| h.is_better_than(b))
                {
                    best = Some(h);
                }
            }
            done += batch;
            if let Some(b) = &best {
                required = required_iterations(
                    b.inliers as f64 / n as f64,
                    config.sample_size,
                    config.confidence,
                    config.max_iterations,
                );
            }
        }

        let found = best.is_some();
        let (mut final_t, mut refit_kept) = (Isometry3::identity(), false);
        if let Some(b) = best {
            final_t = b.t_tgt_from_src;
            if let Some(refit) = problem.refit(&final_t)
                && refit.inliers >= b.inliers
            {
                final_t = refit.t_tgt_from_src;
                refit_kept = true;
            }
        }
        let inliers = problem.inlier_indices(&final_t);
        let (count, sum_sq) = problem.columns.score(&final_t, problem.threshold_sq);
        let fitness = count as f64 / n as f64;
        let inlier_rmse_m = if count > 0 { (sum_sq / count as f64).sqrt() } else { 0.0 };
        tracing::debug!(
            iterations = done,
            validated,
            fitness,
            inlier_rmse_m,
            refit_kept,
            "ransac finished"
        );
        Ok(RansacOutcome {
            estimate: Estimate {
                t_tgt_from_src: final_t,
                valid: found && inliers.len() >= MIN_VALID_INLIERS,
                stages: vec![StageInliers { stage: "ransac", inliers: inliers.clone() }],
                inliers,
            },
            iterations: done,
            hypotheses_validated: validated,
            fitness,
            inlier_rmse_m,
            refit_kept,
        })
    }
}

impl RobustEstimator for Ransac {
    type Error = Error;

    fn name(&self) -> &str {
        "ransac"
    }

    /// [`Ransac::run`] without the statistics.
    ///
    /// # Errors
    /// As [`Ransac::run`].
    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate> {
        self.run(matches).map(|outcome| outcome.estimate)
    }
}

/// Iterations needed to draw an all-inlier sample of size `sample_size` with probability
/// `confidence` when a fraction `fitness` of the correspondences are inliers, capped at
/// `max_iterations`.
fn required_iterations(
    fitness: f64,
    sample_size: usize,
    confidence: f64,
    max_iterations: usize,
) -> usize {
    let all_inlier = fitness.powi(i32::try_from(sample_size).unwrap_or(i32::MAX));
    if all_inlier <= 0.0 {
        return max_iterations;
    }
    // ln_1p keeps precision when fitness^n is tiny, the case that matters at high outlier
    // ratios. confidence = 1 gives −∞ / (negative) = +∞: no early exit.
    let k = (-confidence).ln_1p() / (-all_inlier).ln_1p();
    if k.is_nan() || k >= max_iterations as f64 {
        max_iterations
    } else {
        // k ≥ 0 here; `as` saturates, and a NaN was excluded above.
        k.ceil().max(0.0) as usize
    }
}

/// A validated hypothesis.
#[derive(Debug, Clone)]
struct Hypothesis {
    t_tgt_from_src: Isometry3<f64>,
    inliers: usize,
    /// Sum of the inliers' squared residuals, m²: for equal inlier counts, comparing sums
    /// orders hypotheses exactly as comparing RMSEs does.
    sum_sq: f64,
}

impl Hypothesis {
    fn is_better_than(&self, other: &Self) -> bool {
        self.inliers > other.inliers
            || (self.inliers == other.inliers && self.sum_sq < other.sum_sq)
    }
}

struct ChunkResult {
    best: Option<Hypothesis>,
    validated: usize,
}

struct Problem<'a> {
    src: &'a [Point3<f64>],
    tgt: &'a [Point3<f64>],
    columns: Columns,
    threshold_sq: f64,
    config: &'a RansacConfig,
}

impl Problem<'_> {
    /// `len` iterations drawn from stream `chunk` of the seed.
    fn run_chunk(&self, chunk: u64, len: usize) -> ChunkResult {
        let config = self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(chunk);
        let k = config.sample_size;
        let mut sample = Vec::with_capacity(k);
        let mut s = Vec::with_capacity(k);
        let mut t = Vec::with_capacity(k);
        let mut best: Option<Hypothesis> = None;
        let mut validated = 0;
        for _ in 0..len {
            sample_distinct(&mut rng, self.src.len(), k, &mut sample);
            if let Some(ratio) = config.edge_length_ratio
                && !self.edge_lengths_agree(&sample, ratio)
            {
                continue;
            }
            s.clear();
            t.clear();
            s.extend(sample.iter().map(|&i| self.src[i]));
            t.extend(sample.iter().map(|&i| self.tgt[i]));
            // A degenerate sample (collinear, coincident) is a wasted iteration, not an error.
            let Ok(hypothesis) = fit_unchecked("ransac", &s, &t, None) else {
                continue;
            };
            if let Some(limit_m) = config.distance_check_m {
                let limit_sq = limit_m * limit_m;
                if s.iter().zip(&t).any(|(p, q)| (hypothesis * p - q).norm_squared() > limit_sq) {
                    continue;
                }
            }
            validated += 1;
            let (inliers, sum_sq) = self.columns.score(&hypothesis, self.threshold_sq);
            let candidate = Hypothesis { t_tgt_from_src: hypothesis, inliers, sum_sq };
            // Zero inliers is never a result (Open3D starts from fitness 0 and needs better).
            if inliers > 0 && best.as_ref().is_none_or(|b| candidate.is_better_than(b)) {
                best = Some(candidate);
            }
        }
        ChunkResult { best, validated }
    }

    fn edge_lengths_agree(&self, sample: &[usize], ratio: f64) -> bool {
        for (a, &i) in sample.iter().enumerate() {
            for &j in &sample[a + 1..] {
                let d_src = (self.src[i] - self.src[j]).norm();
                let d_tgt = (self.tgt[i] - self.tgt[j]).norm();
                if d_src < ratio * d_tgt || d_tgt < ratio * d_src {
                    return false;
                }
            }
        }
        true
    }

    /// Indices of the inliers of `t`, ascending; the same classification as [`Columns::score`].
    fn inlier_indices(&self, t: &Isometry3<f64>) -> Vec<u32> {
        let mut out = Vec::new();
        self.columns.for_each_residual_sq(t, |k, d2| {
            if d2 < self.threshold_sq {
                // `run` checked that every index fits in u32.
                out.push(k as u32);
            }
        });
        out
    }

    /// Kabsch on all inliers of `t`, re-validated; `None` when they are too few or degenerate.
    fn refit(&self, t: &Isometry3<f64>) -> Option<Hypothesis> {
        let inliers = self.inlier_indices(t);
        if inliers.len() < 3 {
            return None;
        }
        let s: Vec<_> = inliers.iter().map(|&k| self.src[k as usize]).collect();
        let q: Vec<_> = inliers.iter().map(|&k| self.tgt[k as usize]).collect();
        let refit = fit_unchecked("ransac refit", &s, &q, None).ok()?;
        let (inliers, sum_sq) = self.columns.score(&refit, self.threshold_sq);
        Some(Hypothesis { t_tgt_from_src: refit, inliers, sum_sq })
    }
}

/// Draws `k ≤ n` distinct indices of `0..n` uniformly (Floyd's algorithm: exactly `k` draws,
/// no rejection loop, so a sample near `k = n` costs no more than any other).
fn sample_distinct(rng: &mut ChaCha8Rng, n: usize, k: usize, out: &mut Vec<usize>) {
    out.clear();
    for j in n - k..n {
        let candidate = rng.random_range(0..=j);
        out.push(if out.contains(&candidate) { j } else { candidate });
    }
}

/// Lanes of the validation loop: independent accumulators the compiler maps onto SIMD
/// registers (a single running sum would serialise on floating-point addition order).
const LANES: usize = 4;

/// The matches as structure-of-arrays f64 columns, padded to a multiple of [`LANES`] with
/// entries that can never be inliers (target at infinity), so the validation loop has no
/// remainder.
struct Columns {
    len: usize,
    src: [Vec<f64>; 3],
    tgt: [Vec<f64>; 3],
}

impl Columns {
    fn new(src: &[Point3<f64>], tgt: &[Point3<f64>]) -> Self {
        let len = src.len();
        let padded = len.div_ceil(LANES) * LANES;
        let column = |points: &[Point3<f64>], axis: usize, pad: f64| {
            let mut c: Vec<f64> = points.iter().map(|p| p[axis]).collect();
            c.resize(padded, pad);
            c
        };
        Self {
            len,
            src: std::array::from_fn(|axis| column(src, axis, 0.0)),
            tgt: std::array::from_fn(|axis| column(tgt, axis, f64::INFINITY)),
        }
    }

    /// `(#inliers, Σ inlier residual²)` of `t`: a residual is an inlier when its square is
    /// below `threshold_sq`. The hot loop of RANSAC.
    fn score(&self, t: &Isometry3<f64>, threshold_sq: f64) -> (usize, f64) {
        let r = t.rotation.to_rotation_matrix().into_inner();
        let v = t.translation.vector;
        let (sx, _) = self.src[0].as_chunks::<LANES>();
        let (sy, _) = self.src[1].as_chunks::<LANES>();
        let (sz, _) = self.src[2].as_chunks::<LANES>();
        let (tx, _) = self.tgt[0].as_chunks::<LANES>();
        let (ty, _) = self.tgt[1].as_chunks::<LANES>();
        let (tz, _) = self.tgt[2].as_chunks::<LANES>();
        let mut count = [0usize; LANES];
        let mut sum = [0.0f64; LANES];
        for (((((sx, sy), sz), tx), ty), tz) in sx.iter().zip(sy).zip(sz).zip(tx).zip(ty).zip(tz) {
            for l in 0..LANES {
                let dx = r[(0, 0)] * sx[l] + r[(0, 1)] * sy[l] + r[(0, 2)] * sz[l] + v.x - tx[l];
                let dy = r[(1, 0)] * sx[l] + r[(1, 1)] * sy[l] + r[(1, 2)] * sz[l] + v.y - ty[l];
                let dz = r[(2, 0)] * sx[l] + r[(2, 1)] * sy[l] + r[(2, 2)] * sz[l] + v.z - tz[l];
                let d2 = dx * dx + dy * dy + dz * dz;
                let inside = d2 < threshold_sq;
                count[l] += usize::from(inside);
                sum[l] += if inside { d2 } else { 0.0 };
            }
        }
        (count.iter().sum(), sum.iter().sum())
    }

    /// Calls `f(k, residual²)` for every match, with the arithmetic of [`Columns::score`] so
    /// that both classify every match identically.
    fn for_each_residual_sq(&self, t: &Isometry3<f64>, mut f: impl FnMut(usize, f64)) {
        let r = t.rotation.to_rotation_matrix().into_inner();
        let v = t.translation.vector;
        let [sx, sy, sz] = &self.src;
        let [tx, ty, tz] = &self.tgt;
        for k in 0..self.len {
            let dx = r[(0, 0)] * sx[k] + r[(0, 1)] * sy[k] + r[(0, 2)] * sz[k] + v.x - tx[k];
            let dy = r[(1, 0)] * sx[k] + r[(1, 1)] * sy[k] + r[(1, 2)] * sz[k] + v.y - ty[k];
            let dz = r[(2, 0)] * sx[k] + r[(2, 1)] * sy[k] + r[(2, 2)] * sz[k] + v.z - tz[k];
            f(k, dx * dx + dy * dy + dz * dz);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};

    use super::*;
    use crate::testkit::{SyntheticMatchesConfig, synthetic_matches};

    /// Open3D's API defaults plus both checkers, the usual way to run it.
    fn checked(distance_m: f64, seed: u64) -> RansacConfig {
        RansacConfig {
            edge_length_ratio: Some(0.9),
            distance_check_m: Some(distance_m),
            seed,
            ..RansacConfig::open3d(distance_m)
        }
    }

    fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
    }

    fn assert_recovers(config: RansacConfig, n: usize, outlier_ratio: f64, seed: u64) {
        let problem =
            synthetic_matches(&SyntheticMatchesConfig::cube(n, outlier_ratio, seed)).unwrap();
        let max_iterations = config.max_iterations;
        let outcome = Ransac::new(config).unwrap().run(&problem.matches).unwrap();
        let est = &outcome.estimate;
        let rot = rotation_error_deg(&est.t_tgt_from_src, &problem.t_tgt_from_src);
        let trans = translation_error_m(&est.t_tgt_from_src, &problem.t_tgt_from_src);
        let context = format!(
            "outliers {outlier_ratio}, seed {seed}: {rot:.3}°, {trans:.4} m, {} iterations",
            outcome.iterations
        );
        assert!(est.valid, "{context}");
        assert!(rot < 2.0 && trans < 0.05, "{context}");
        // Nearly every true inlier is found (σ = 1 cm against a 5 cm threshold), and accidental
        // outliers are rare.
        let truth: std::collections::BTreeSet<u32> = problem.inliers.iter().copied().collect();
        let found = est.inliers.iter().filter(|k| truth.contains(k)).count();
        assert!(found as f64 >= 0.95 * truth.len() as f64, "{context}");
        assert!(est.inliers.len() - found <= truth.len() / 10 + 2, "{context}");
        assert!(est.inliers.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(est.stages.len(), 1);
        assert_eq!(est.stages[0].inliers, est.inliers);
        assert!(outcome.iterations <= max_iterations);
    }

    #[test]
    fn recovers_motion_at_high_outlier_ratios() {
        for (i, ratio) in [0.5, 0.8, 0.9, 0.95].into_iter().enumerate() {
            for seed in [10, 11] {
                let seed = seed + 100 * i as u64;
                assert_recovers(checked(0.05, seed), 1000, ratio, seed);
            }
        }
    }

    #[test]
    fn recovers_with_plain_open3d_and_fcgf_presets() {
        assert_recovers(RansacConfig { seed: 3, ..RansacConfig::open3d(0.05) }, 1000, 0.8, 3);
        let fcgf = RansacConfig { max_iterations: 100_000, seed: 4, ..RansacConfig::fcgf(0.035) };
        assert_recovers(fcgf, 1000, 0.8, 4);
    }

    #[test]
    fn exits_early_at_low_outlier_ratio() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(1000, 0.5, 5)).unwrap();
        let outcome = Ransac::new(checked(0.05, 5)).unwrap().run(&problem.matches).unwrap();
        // 0.5³ = 1/8: 52 iterations give 0.999, so the first batch settles it.
        assert_eq!(outcome.iterations, BATCH_ITERATIONS);
        assert!(outcome.hypotheses_validated > 0 && outcome.refit_kept);
        assert!((outcome.fitness - 0.5).abs() < 0.03);
        // The refit averages the noise: RMSE close to σ√3 ≈ 1.7 cm.
        assert!(outcome.inlier_rmse_m < 0.025, "{}", outcome.inlier_rmse_m);
    }

    #[test]
    fn identical_results_on_one_and_two_threads() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(800, 0.9, 6)).unwrap();
        for config in [checked(0.05, 6), RansacConfig::open3d(0.05)] {
            let ransac = Ransac::new(config).unwrap();
            let one = in_pool(1, || ransac.run(&problem.matches)).unwrap();
            let two = in_pool(2, || ransac.run(&problem.matches)).unwrap();
            let again = in_pool(2, || ransac.run(&problem.matches)).unwrap();
            assert!(one.iterations > BATCH_ITERATIONS, "several batches run");
            assert_eq!(one, two);
            assert_eq!(two, again);
        }
        // A different seed draws different samples.
        let a = Ransac::new(checked(0.05, 1)).unwrap().run(&problem.matches);
        let b = Ransac::new(checked(0.05, 2)).unwrap().run(&problem.matches);
        assert_ne!(a.unwrap(), b.unwrap());
    }

    #[test]
    fn swapped_matches_give_the_inverse() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(1000, 0.8, 7)).unwrap();
        let ransac = Ransac::new(checked(0.05, 7)).unwrap();
        let forward = ransac.estimate(&problem.matches).unwrap();
        let backward = ransac.estimate(&problem.matches.swapped()).unwrap();
        assert!(forward.valid && backward.valid);
        let inverse = backward.t_tgt_from_src.inverse();
        assert!(rotation_error_deg(&forward.t_tgt_from_src, &inverse) < 0.2);
        assert!(translation_error_m(&forward.t_tgt_from_src, &inverse) < 0.005);
    }

    #[test]
    fn degenerate_inputs_error_or_are_invalid() {
        let ransac = Ransac::new(checked(0.05, 8)).unwrap();
        let p = |x: f64| Point3::new(x, 2.0 * x, -x);
        let two = MatchedPoints::new(vec![p(0.0), p(1.0)], vec![p(0.0), p(1.0)]).unwrap();
        assert!(matches!(
            ransac.estimate(&two),
            Err(Error::TooFewCorrespondences { needed: 3, got: 2, .. })
        ));
        assert!(matches!(
            ransac.estimate(&MatchedPoints::default()),
            Err(Error::TooFewCorrespondences { got: 0, .. })
        ));
        let four = Ransac::new(RansacConfig::fcgf(0.05)).unwrap();
        let three = MatchedPoints::new(vec![p(0.0); 3], vec![p(0.0); 3]).unwrap();
        assert!(matches!(
            four.estimate(&three),
            Err(Error::TooFewCorrespondences { needed: 4, .. })
        ));

        let line: Vec<_> = (0..50).map(|i| p(0.1 * i as f64)).collect();
        let collinear = MatchedPoints::new(line.clone(), line).unwrap();
        let duplicates = MatchedPoints::new(vec![p(1.0); 50], vec![p(2.0); 50]).unwrap();
        for (name, m) in [("collinear", collinear), ("duplicates", duplicates)] {
            let est = ransac.estimate(&m).unwrap();
            assert!(!est.valid, "{name}");
            let plain = Ransac::new(RansacConfig::open3d(0.05)).unwrap();
            assert!(!plain.estimate(&m).unwrap().valid, "{name}");
        }

        let mut bad = vec![p(0.0), p(1.0), Point3::new(0.0, 1.0, 0.0)];
        let good = bad.clone();
        bad[1].x = f64::INFINITY;
        // Non-finite input never reaches an estimator: `MatchedPoints` refuses it.
        assert!(MatchedPoints::new(bad, good).is_err());
    }

    #[test]
    fn pure_outliers_do_not_panic() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(200, 1.0, 9)).unwrap();
        let config = RansacConfig { max_iterations: 3000, ..checked(0.05, 9) };
        let outcome = Ransac::new(config).unwrap().run(&problem.matches).unwrap();
        assert_eq!(outcome.iterations, 3000);
        assert!(outcome.fitness < 0.05);
    }

    #[test]
    fn config_validation() {
        for preset in
            [RansacConfig::open3d(0.05), RansacConfig::fcgf(0.025), RansacConfig::ms_svconv_demo()]
        {
            assert!(preset.validate().is_ok(), "{preset:?}");
        }
        let base = checked(0.05, 0);
        let bad = [
            RansacConfig { max_correspondence_distance_m: 0.0, ..base.clone() },
            RansacConfig { max_correspondence_distance_m: f64::NAN, ..base.clone() },
            RansacConfig { sample_size: 2, ..base.clone() },
            RansacConfig { edge_length_ratio: Some(1.5), ..base.clone() },
            RansacConfig { edge_length_ratio: Some(0.0), ..base.clone() },
            RansacConfig { distance_check_m: Some(-1.0), ..base.clone() },
            RansacConfig { max_iterations: 0, ..base.clone() },
            RansacConfig { confidence: 1.5, ..base.clone() },
        ];
        for config in bad {
            assert!(matches!(config.validate(), Err(Error::InvalidConfig { .. })), "{config:?}");
            assert!(Ransac::new(config).is_err());
        }
    }

    #[test]
    fn iteration_count_formula() {
        assert_eq!(required_iterations(0.3, 3, 0.999, 100_000), 253);
        assert_eq!(required_iterations(0.0, 3, 0.999, 100_000), 100_000);
        assert_eq!(required_iterations(0.3, 3, 1.0, 100_000), 100_000);
        assert_eq!(required_iterations(1.0, 3, 0.999, 100_000), 0);
        assert_eq!(required_iterations(0.05, 3, 0.999, 100_000), 55_259);
        assert_eq!(required_iterations(0.01, 4, 0.999, 4_000_000), 4_000_000);
    }

    #[test]
    fn floyd_sampling_is_distinct_and_in_range() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut out = Vec::new();
        let mut seen = [0usize; 5];
        for _ in 0..2000 {
            sample_distinct(&mut rng, 5, 3, &mut out);
            let mut sorted = out.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), 3);
            for &i in &out {
                seen[i] += 1;
            }
        }
        // Uniform: each index in 3/5 of the samples.
        assert!(seen.iter().all(|&c| (1100..1300).contains(&c)), "{seen:?}");
        sample_distinct(&mut rng, 3, 3, &mut out);
        out.sort_unstable();
        assert_eq!(out, [0, 1, 2]);
    }

    #[test]
    fn validation_loop_matches_naive_residuals() {
        let problem = synthetic_matches(&SyntheticMatchesConfig::cube(103, 0.5, 12)).unwrap();
        let m = &problem.matches;
        let columns = Columns::new(m.src(), m.tgt());
        let t = problem.t_tgt_from_src;
        let threshold_sq = 0.03f64.powi(2);
        let (count, sum) = columns.score(&t, threshold_sq);
        let naive: Vec<f64> = m
            .src()
            .iter()
            .zip(m.tgt())
            .map(|(s, q)| (t * s - q).norm_squared())
            .filter(|d2| *d2 < threshold_sq)
            .collect();
        assert_eq!(count, naive.len());
        assert!((sum - naive.iter().sum::<f64>()).abs() < 1e-12);
    }

    /// Not an assertion on time (CI machines vary): prints the cost of a typical run, for
    /// `cargo test --release -p msreg-robust -- --nocapture ransac_timing`.
    #[test]
    fn ransac_timing() {
        for outlier_ratio in [0.7, 0.9] {
            let problem =
                synthetic_matches(&SyntheticMatchesConfig::cube(2000, outlier_ratio, 13)).unwrap();
            for (name, config) in [
                ("open3d+checkers", checked(0.05, 13)),
                ("open3d (no checkers)", RansacConfig::open3d(0.05)),
                (
                    "fcgf (n=4)",
                    RansacConfig {
                        max_correspondence_distance_m: 0.05,
                        distance_check_m: Some(0.05),
                        ..RansacConfig::fcgf(0.05)
                    },
                ),
            ] {
                let ransac = Ransac::new(config).unwrap();
                for threads in [1, 2] {
                    let (outcome, elapsed) = in_pool(threads, || {
                        let start = Instant::now();
                        let outcome = ransac.run(&problem.matches);
                        (outcome, start.elapsed())
                    });
                    let outcome = outcome.unwrap();
                    assert!(outcome.estimate.valid);
                    eprintln!(
                        "ransac {name}, 2000 matches, {:.0}% outliers, {threads} thread(s): \
                         {:.2} ms, {} iterations, {} validated, fitness {:.3}",
                        outlier_ratio * 100.0,
                        elapsed.as_secs_f64() * 1e3,
                        outcome.iterations,
                        outcome.hypotheses_validated,
                        outcome.fitness
                    );
                }
            }
        }
    }
}
