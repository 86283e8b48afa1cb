//! The evaluation engine (`cargo xtask eval`): every pair of a dataset through describe → FMR → match →
//! estimate (→ refine) → metrics, with the descriptor cache, resumable JSON-lines results, the
//! per-scene table, and the comparison charts of [`plots`] (../shared/SPEC.md §4.1).
//!
//! Per pair, on the clouds the loader returns:
//! 1. each fragment is voxelised with normals and described ([`msreg::Pipeline::prepare`],
//!    the chosen [`AnyDescriptor`]), or read from the [`cache`];
//! 2. **FMR**: `num_points` random points per cloud, mutual nearest neighbours in descriptor
//!    space, inlier ratio at τ1 ([`crate::metrics::pair_match_stats`]);
//! 3. the matcher draws the same subsets (same seed and sampling), so the estimator runs on
//!    exactly the FMR matches, as in the paper;
//! 4. RRE / RTE / success, the SRE on the sampled source points, and the official RR error
//!    for non-consecutive pairs with a gt.info record.

pub mod cache;
pub mod plots;
pub mod results;
pub mod sweep;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::datasets::{self, Dataset, EvalPair, Fragment, LoadOptions, PairList};
use crate::error::ResultExt as _;
use crate::metrics::{
    FmrConfig, StageTimes, SuccessThresholds, information_error, pair_match_stats,
    registration_errors, scaled_registration_error,
};
use crate::perturb::{PerturbConfig, Perturbation, perturb_pair};
use crate::report::{
    PairResult, Summary, SummaryConfig, VerifiedCandidate, render_markdown, summarize,
};
use crate::splits::{Split, TrainingScans};
use msreg_geometry::PointCloud;
use msreg_geometry::transform::matrix_rows;
use msreg_robust::Teaser;
use nalgebra::{Isometry3, Point3};
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use cache::CachedFragment;
use msreg::estimator::{MacOverrides, Sc2Overrides, teaser_config};
use msreg::free_space::matches_within;
use msreg::pipeline::configured;
use msreg::{
    AnyDescriptor, AnyEstimator, ConfigurablePipeline, DescribeAt, DescriptorChoice, EstimatorKind,
    NormalsTowards, PipelineConfig, auto_base_voxel_for_pair,
};
use results::{ResultWriter, read_finished};

/// Everything an evaluation run depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// The dataset family.
    pub dataset: Dataset,
    /// Its folder.
    pub root: PathBuf,
    /// Loader options (frame pairing, Fontana's local problems, the pair list).
    pub load: LoadOptions,
    /// The descriptor.
    pub descriptor: DescriptorChoice,
    /// The estimator.
    pub estimator: EstimatorKind,
    /// Base voxel, metres; `None`: the dataset's default, else chosen per pair from the data.
    pub base_voxel_m: Option<f32>,
    /// Random points per cloud for FMR and matching (5000 in the paper).
    pub num_points: usize,
    /// τ1, metres (0.1 in the paper).
    pub tau1_m: f64,
    /// τ2 of the table (0.05 in the paper).
    pub tau2: f64,
    /// τ2 values of the FMR curve.
    pub tau2_curve: Vec<f64>,
    /// Success thresholds.
    pub thresholds: SuccessThresholds,
    /// Normal orientation.
    pub normals_towards: NormalsTowards,
    /// Point-to-plane ICP after the estimator (not in the paper's protocol).
    pub refine: bool,
    /// Give the estimator the `k` nearest descriptors of every point both ways, the 5000 most
    /// confident (issue #22) instead of the mutual matches; FMR keeps the mutual test.
    pub knn: Option<usize>,
    /// Verify this many of the estimator's hypotheses on the dense clouds, the best ICP
    /// fitness winning, or the free-space rule with `free_space`
    /// ([`msreg::PipelineConfig::verify_hypotheses`]; needs `refine`).
    pub verify: Option<usize>,
    /// Give verification the sensor positions the dataset knows
    /// ([`crate::datasets::Fragment::viewpoint`]), so that it chooses by free space
    /// ([`msreg::free_space`]) instead of fitness.
    pub free_space: bool,
    /// The free-space rule, when `free_space` (`None`: the default,
    /// [`msreg::free_space::FreeSpaceConfig::default`]).
    pub free_space_rule: Option<msreg::free_space::FreeSpaceRule>,
    /// TEASER's noise bound, metres; `None`: 0.1 m scaled by `base voxel / 0.025`.
    pub noise_bound_m: Option<f64>,
    /// Changes to SC²-PCR's defaults at each pair's voxel (none by default).
    pub sc2: Sc2Overrides,
    /// Changes to MAC's defaults at each pair's voxel (none by default).
    pub mac: MacOverrides,
    /// Seed of every random choice.
    pub seed: u64,
    /// Applied to every pair, in order, before it is evaluated (the robustness harness,
    /// [`crate::perturb`]); the ground truth follows them exactly.
    pub perturbations: Vec<Perturbation>,
    /// The held-out split: when set, a pair with a cloud outside its `test` group, or one the
    /// model trained on, is refused before anything is evaluated.
    pub split: Option<Split>,
    /// Pairs evaluated at the same time (each pair also uses every thread inside).
    pub jobs: usize,
    /// Evaluate at most this many pairs (in dataset order), for quick looks.
    pub max_pairs: Option<usize>,
    /// Evaluate only shard `index` of `count`: the pairs whose position in dataset order
    /// (after `max_pairs`) is `index` modulo `count`. Not part of the run's fingerprint, so
    /// that [`merge`] joins the shards' results into the unsharded run's.
    pub shard: Option<Shard>,
    /// The descriptor cache folder.
    pub cache_dir: PathBuf,
    /// The per-pair JSON-lines file (appended, and read back to resume).
    pub json_path: PathBuf,
}

impl EvalConfig {
    /// The paper's protocol on `dataset` at `root`, FPFH + `estimator`, writing under
    /// `out_dir` (`pairs.jsonl`, `cache/`).
    pub fn paper(dataset: Dataset, root: &Path, estimator: EstimatorKind, out_dir: &Path) -> Self {
        Self {
            dataset,
            root: root.to_path_buf(),
            load: LoadOptions::standard(),
            descriptor: DescriptorChoice::Fpfh,
            estimator,
            base_voxel_m: None,
            num_points: 5000,
            tau1_m: 0.1,
            tau2: crate::metrics::PAPER_INLIER_RATIO_THRESHOLD,
            tau2_curve: (0..=20).map(|i| f64::from(i) * 0.01).collect(),
            thresholds: dataset.thresholds(),
            // Frame-independent: a benchmark's files need not be in their sensor's frame
            // (Fontana's ETH clouds share a world frame), and --perturb moves them.
            normals_towards: NormalsTowards::Consistent,
            refine: false,
            knn: None,
            verify: None,
            free_space: false,
            free_space_rule: None,
            noise_bound_m: None,
            sc2: Sc2Overrides::default(),
            mac: MacOverrides::default(),
            seed: 0,
            perturbations: Vec::new(),
            split: None,
            jobs: 1,
            max_pairs: None,
            shard: None,
            cache_dir: out_dir.join("cache"),
            json_path: out_dir.join("pairs.jsonl"),
        }
    }

    /// Every setting that changes a pair's result, as one string (the resume key).
    pub fn fingerprint(&self) -> String {
        format!(
            "dataset={} descriptor={} model={:?} model_fnv64={:?} estimator={} voxel={:?} \
             points={} tau1={} rot<{} trans<{} normals={:?} refine={} noise_bound={:?} seed={} \
             perturb={} knn={:?}{}{}{}{}",
            self.dataset.name(),
            self.descriptor.name(),
            self.descriptor.model().and_then(Path::file_name),
            // The model's content, not its path or time: shards on other machines merge, and
            // a model retrained in place is another run whose old results must not resume.
            self.descriptor.model().and_then(file_digest),
            self.estimator.name(),
            self.base_voxel_m.or(self.dataset.default_base_voxel_m()),
            self.num_points,
            self.tau1_m,
            self.thresholds.rotation_deg,
            self.thresholds.translation_m,
            self.normals_towards,
            self.refine,
            self.noise_bound_m,
            self.seed,
            self.perturbation_label(),
            self.knn,
            // Absent when unset, so that earlier runs' results still resume.
            self.verify.map(|k| format!(" verify={k}")).unwrap_or_default(),
            match (self.free_space, self.free_space_rule) {
                (false, _) => String::new(),
                (true, None) => " free_space".into(),
                (true, Some(rule)) => format!(" free_space={rule:?}"),
            },
            if self.sc2.is_empty() { String::new() } else { format!(" sc2={:?}", self.sc2) },
            if self.mac.is_empty() { String::new() } else { format!(" mac={:?}", self.mac) },
        )
    }

    /// The perturbations as the command line writes them (`so3+thin:0.3`), `none` without.
    pub fn perturbation_label(&self) -> String {
        if self.perturbations.is_empty() {
            return "none".into();
        }
        self.perturbations.iter().map(ToString::to_string).collect::<Vec<_>>().join("+")
    }
}

/// Told how a run advances (a progress bar, a log line). Every method defaults to nothing.
pub trait Progress: Sync {
    /// The run starts, with `pairs` pairs to evaluate (resumed ones not counted).
    fn start(&self, pairs: usize) {
        let _ = pairs;
    }
    /// One pair is done (evaluated or failed).
    fn pair_done(&self) {}
    /// The run is over.
    fn finish(&self) {}
}

/// A [`Progress`] that reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}

/// FNV-1a over a file's bytes (stable across machines and builds, unlike std's hasher), or
/// `None` when it cannot be read.
fn file_digest(path: &Path) -> Option<u64> {
    let bytes = std::fs::read(path).ok()?;
    Some(
        bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        }),
    )
}

/// One of `count` disjoint parts of a dataset (`--shard INDEX/COUNT`, 0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    /// Part `index` of `count`.
    ///
    /// # Errors
    /// Unless `count ≥ 1` and `index < count`.
    pub fn new(index: usize, count: usize) -> crate::Result<Self> {
        crate::error::ensure!(
            count >= 1 && index < count,
            "--shard wants I/N with 0 <= I < N, got {index}/{count}"
        );
        Ok(Self { index, count })
    }

    /// Which part, `0 ≤ index < count`.
    pub fn index(self) -> usize {
        self.index
    }

    /// How many parts.
    pub fn count(self) -> usize {
        self.count
    }

    /// Parses `I/N` (`0/3`, `2/3`).
    ///
    /// # Errors
    /// Unless it is two integers with `N ≥ 1` and `I < N`.
    pub fn parse(spec: &str) -> crate::Result<Self> {
        let bad = || crate::Error::Eval(format!("--shard wants I/N with 0 <= I < N, got {spec:?}"));
        let (index, count) = spec.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (index.trim().parse().map_err(|_| bad())?, count.trim().parse().map_err(|_| bad())?);
        Self::new(index, count).map_err(|_| bad())
    }

    /// Whether the pair at `position` (in dataset order) is this shard's.
    pub fn contains(self, position: usize) -> bool {
        position % self.count == self.index
    }
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct EvalReport {
    /// The loader's pairs and skipped items.
    pub list: PairList,
    /// One result per evaluated pair, in dataset order (resumed ones included).
    pub results: Vec<PairResult>,
    /// Pairs that could not be evaluated (unreadable file, empty cloud), with the reason.
    pub failed: Vec<(String, String)>,
    /// How many results came from an earlier run.
    pub resumed: usize,
    /// The aggregated table (`None` when no pair was evaluated).
    pub summary: Option<Summary>,
    /// The Markdown report.
    pub markdown: String,
    /// The summary's settings (τ2, the FMR curve, thresholds), for [`plots`].
    pub summary_config: SummaryConfig,
}

/// Runs the evaluation `config` describes.
///
/// # Errors
/// If the dataset cannot be loaded, the descriptor is unavailable, or the results file cannot
/// be written. A pair that fails is reported in [`EvalReport::failed`], not an error.
pub fn run(config: &EvalConfig) -> crate::Result<EvalReport> {
    run_with(config, &Silent)
}

/// [`run`], telling `progress` as pairs finish.
///
/// # Errors
/// As [`run`].
pub fn run_with(config: &EvalConfig, progress: &dyn Progress) -> crate::Result<EvalReport> {
    crate::error::ensure!(config.num_points > 0, "--points must be positive");
    crate::error::ensure!(config.jobs > 0, "--jobs must be positive");
    // Loaded once (and before any work, so that a missing model fails fast); each pair
    // rescales it to its base voxel.
    let descriptor = AnyDescriptor::new(
        &config.descriptor,
        &PipelineConfig::for_base_voxel(0.025, config.seed),
    )?;
    let list = datasets::load(config.dataset, &config.root, &config.load).with_context(|| {
        format!("loading {} from {}", config.dataset.name(), config.root.display())
    })?;
    for s in &list.skipped {
        tracing::debug!(scene = %s.scene, item = %s.item, reason = %s.reason, "skipped");
    }
    tracing::info!(pairs = list.pairs.len(), skipped = list.skipped.len(), "dataset loaded");
    let training = training_scans(&config.descriptor)?;
    // Over every pair of the run, not only this shard's: a shard refuses what the unsharded
    // run would refuse.
    let all: Vec<&EvalPair> = selected_pairs(&list, config).collect();
    check_held_out(&all, config.split.as_ref(), &training)?;
    let pairs: Vec<&EvalPair> = all
        .into_iter()
        .enumerate()
        .filter(|(i, _)| config.shard.is_none_or(|s| s.contains(*i)))
        .map(|(_, p)| p)
        .collect();

    let fingerprint = config.fingerprint();
    let (mut done, ignored) = read_finished(&config.json_path, &fingerprint)?;
    if ignored > 0 {
        tracing::warn!(ignored, file = %config.json_path.display(), "lines of another run (or unreadable) ignored");
    }
    let key = |p: &EvalPair| (p.scene.clone(), p.pair_id.clone());
    let pending: Vec<&EvalPair> =
        pairs.iter().copied().filter(|p| !done.contains_key(&key(p))).collect();
    let resumed = pairs.len() - pending.len();
    if resumed > 0 {
        tracing::info!(resumed, "pairs already evaluated in an earlier run");
    }

    let writer = ResultWriter::open(&config.json_path, &fingerprint)?;
    progress.start(pending.len());
    let mut failed = Vec::new();
    // At most `jobs` pairs in flight bounds memory; each pair parallelises inside.
    for chunk in pending.chunks(config.jobs) {
        let outcomes: Vec<_> = chunk
            .par_iter()
            .map(|pair| {
                let outcome = evaluate_pair(pair, config, &descriptor).map(|mut r| {
                    r.seen_in_training = training.seen(pair);
                    r
                });
                if let Ok(result) = &outcome {
                    writer.append(result)?;
                }
                progress.pair_done();
                Ok::<_, crate::Error>((*pair, outcome))
            })
            .collect::<crate::Result<_>>()?;
        for (pair, outcome) in outcomes {
            match outcome {
                Ok(result) => {
                    done.insert(key(pair), result);
                }
                Err(e) => {
                    tracing::warn!(scene = %pair.scene, pair = %pair.pair_id, "pair failed: {e:#}");
                    failed.push((format!("{}/{}", pair.scene, pair.pair_id), format!("{e:#}")));
                }
            }
        }
    }
    progress.finish();

    let results: Vec<PairResult> = pairs.iter().filter_map(|p| done.remove(&key(p))).collect();
    finish(config, list, results, failed, resumed)
}

/// The pairs `config` evaluates when unsharded: the dataset's, at most `max_pairs`.
fn selected_pairs<'a>(
    list: &'a PairList,
    config: &EvalConfig,
) -> impl Iterator<Item = &'a EvalPair> {
    list.pairs.iter().take(config.max_pairs.unwrap_or(usize::MAX))
}

/// Joins the results files of the shards of the run `config` describes (`config.shard`
/// ignored) into that run's report, and writes their lines, in dataset order, to
/// `config.json_path` (its lines of other runs kept): the file an unsharded run would have
/// written, pair for pair (times aside). A pair in no shard's file (it failed there, or its
/// shard did not run) is reported as failed. With `config.split`, the pairs are checked as
/// the unsharded run checks them.
///
/// # Errors
/// If the dataset cannot be loaded, a pair is not held out under the split, a file cannot be
/// read, a file holds no line of this run (another configuration's shards), or two files
/// hold the same pair (shards of two different partitions).
pub fn merge(config: &EvalConfig, shard_files: &[PathBuf]) -> crate::Result<EvalReport> {
    let list = datasets::load(config.dataset, &config.root, &config.load).with_context(|| {
        format!("loading {} from {}", config.dataset.name(), config.root.display())
    })?;
    let all: Vec<&EvalPair> = selected_pairs(&list, config).collect();
    check_held_out(&all, config.split.as_ref(), &training_scans(&config.descriptor)?)?;
    let fingerprint = config.fingerprint();
    let mut done = results::Finished::new();
    for file in shard_files {
        let (found, ignored) = read_finished(file, &fingerprint)?;
        crate::error::ensure!(
            !found.is_empty(),
            "{} has no result of this run ({ignored} lines of other runs): shards are merged \
             with the flags they were run with, --shard aside",
            file.display()
        );
        for (key, result) in found {
            crate::error::ensure!(
                !done.contains_key(&key),
                "pair {}/{} is in two shard files (the last: {}): merge the files of one \
                 partition",
                key.0,
                key.1,
                file.display()
            );
            done.insert(key, result);
        }
    }
    let mut results = Vec::new();
    let mut failed = Vec::new();
    for pair in all {
        match done.remove(&(pair.scene.clone(), pair.pair_id.clone())) {
            Some(result) => results.push(result),
            None => failed.push((
                format!("{}/{}", pair.scene, pair.pair_id),
                "in no shard's results (it failed there, or its shard did not run)".to_owned(),
            )),
        }
    }
    results::write_all(&config.json_path, &fingerprint, &results)?;
    finish(config, list, results, failed, 0)
}

/// The report of a finished run.
fn finish(
    config: &EvalConfig,
    list: PairList,
    results: Vec<PairResult>,
    failed: Vec<(String, String)>,
    resumed: usize,
) -> crate::Result<EvalReport> {
    let title = format!(
        "{} ({}): {} + {}{}{}",
        config.dataset.name(),
        config.root.display(),
        config.descriptor.name(),
        config.estimator.name(),
        if config.refine { " + icp" } else { "" },
        if config.perturbations.is_empty() {
            String::new()
        } else {
            format!(", perturbed: {}", config.perturbation_label())
        }
    );
    let (summary, markdown, summary_config) = report(&title, &list, &results, &failed, config)?;
    Ok(EvalReport { list, results, failed, resumed, summary, markdown, summary_config })
}

/// The scans the learned model trained on, from its provenance (none for FPFH). Its
/// `training_data` paths are relative to where the training ran: the working directory, as
/// for the shipped models run from the repository root.
fn training_scans(descriptor: &DescriptorChoice) -> crate::Result<TrainingScans> {
    let Some(model) = descriptor.model() else { return Ok(TrainingScans::default()) };
    let file = msreg_model::model_file::read_model_file(model, &candle_core::Device::Cpu)
        .with_context(|| format!("reading the provenance of {}", model.display()))?;
    Ok(TrainingScans::from_entries(&file.provenance.training_data, Path::new(".")))
}

/// With a split, refuses the run if a pair is not held out: a cloud outside the split's
/// `test` group, or one the model trained on.
fn check_held_out(
    pairs: &[&EvalPair],
    split: Option<&Split>,
    training: &TrainingScans,
) -> crate::Result<()> {
    let Some(split) = split else { return Ok(()) };
    let refused: Vec<String> = pairs
        .iter()
        .filter_map(|p| {
            let why = split.refusal(p).or_else(|| {
                training.seen(p).then(|| "a cloud is in the model's training data".to_owned())
            })?;
            Some(format!("{}/{}: {why}", p.scene, p.pair_id))
        })
        .collect();
    crate::error::ensure!(
        refused.is_empty(),
        "{} of {} pairs are not held out under split {} (leave out --split for a transductive \
         run, whose seen pairs are marked):\n  {}",
        refused.len(),
        pairs.len(),
        split.name,
        refused.join("\n  ")
    );
    Ok(())
}

fn report(
    title: &str,
    list: &PairList,
    results: &[PairResult],
    failed: &[(String, String)],
    config: &EvalConfig,
) -> crate::Result<(Option<Summary>, String, SummaryConfig)> {
    let mut skipped_per_scene = BTreeMap::new();
    for s in &list.skipped {
        *skipped_per_scene.entry(s.scene.clone()).or_insert(0) += 1;
    }
    let summary_config = SummaryConfig {
        tau2: config.tau2,
        tau2_curve: config.tau2_curve.clone(),
        thresholds: config.thresholds,
        skipped_per_scene,
    };
    let mut classes: BTreeMap<String, usize> = BTreeMap::new();
    for skipped in &list.skipped {
        *classes.entry(skip_kind(&skipped.item, &skipped.reason)).or_insert(0) += 1;
    }
    let reasons: Vec<String> = classes.iter().map(|(kind, n)| format!("{kind}: {n}")).collect();
    let mut notes = format!(
        "\n{} pairs evaluated, {} skipped by the loader ({}), {} failed.\n",
        results.len(),
        list.skipped.len(),
        if reasons.is_empty() { "none".to_owned() } else { reasons.join("; ") },
        failed.len()
    );
    for (pair, why) in failed {
        notes += &format!("- failed {pair}: {why}\n");
    }
    let seen = results.iter().filter(|r| r.seen_in_training).count();
    if seen > 0 {
        notes += &format!(
            "{seen} of {} pairs have a cloud the model trained on: transductive figures, not \
             held-out ones.\n",
            results.len()
        );
    }
    if let Some(split) = &config.split {
        notes += &format!("Every pair is held out under split {}.\n", split.name);
    }
    if results.is_empty() {
        return Ok((
            None,
            format!("### {title}\n\nNo pair was evaluated.\n{notes}"),
            summary_config,
        ));
    }
    let summary = summarize(results, summary_config.clone())?;
    let markdown = render_markdown(title, &summary) + &notes;
    Ok((Some(summary), markdown, summary_config))
}

/// A class of skipped items for the notes under the table.
fn skip_kind(item: &str, reason: &str) -> String {
    match item {
        "scene" | "sequence" if reason.starts_with("no folder") => "scenes without a folder".into(),
        "scene" | "sequence" => format!("unusable sequences ({reason})"),
        _ if reason.contains("missing") => "pairs or frames with a missing file".into(),
        _ => format!("{item}: {reason}"),
    }
}

/// The base voxel of `pair`: `--voxel`, else the learned descriptor's finest grid, else the
/// dataset value, else chosen from both clouds.
fn base_voxel(
    pair: &EvalPair,
    config: &EvalConfig,
    descriptor: &AnyDescriptor,
) -> crate::Result<f32> {
    // The learned descriptor brings its own finest grid; --voxel still overrides it.
    let model_grid = descriptor.finest_grid_m().map(|g| g as f32);
    if let Some(v) = config.base_voxel_m.or(model_grid).or(config.dataset.default_base_voxel_m()) {
        crate::error::ensure!(v.is_finite() && v > 0.0, "the base voxel must be positive, got {v}");
        return Ok(v);
    }
    let src = datasets::load_fragment(&pair.src)?;
    let tgt = datasets::load_fragment(&pair.tgt)?;
    Ok(auto_base_voxel_for_pair(&src, &tgt)?)
}

/// The pipeline configuration of one pair.
fn pipeline_config(config: &EvalConfig, base_voxel_m: f32) -> PipelineConfig {
    let mut p = PipelineConfig::for_base_voxel(base_voxel_m, config.seed);
    p.normals_towards = config.normals_towards;
    p.refine = config.refine;
    p.max_match_points = Some(config.num_points);
    p.knn = config.knn;
    if let Some(rule) = config.free_space_rule {
        p.free_space.rule = rule;
    }
    p.verify_hypotheses = config.verify;
    // The paper's protocol: the estimator sees the FMR matches of `num_points` random points
    // of the described cloud, not one point per FPFH voxel as `register` matches.
    p.match_voxel_factor = None;
    if matches!(config.descriptor, DescriptorChoice::Msvconv { .. }) {
        p.describe_at = DescribeAt::BaseGrid;
    }
    p
}

/// The pipeline of one pair: `register`'s stages and defaults, TEASER's bound from
/// `--noise-bound` when given.
fn pipeline(
    config: &EvalConfig,
    p: &PipelineConfig,
    descriptor: AnyDescriptor,
) -> crate::Result<ConfigurablePipeline> {
    let estimator = match (config.estimator, config.noise_bound_m) {
        (EstimatorKind::Teaser, Some(noise_bound_m)) => {
            AnyEstimator::Teaser(Teaser::new(msreg_robust::TeaserConfig {
                noise_bound_m,
                ..teaser_config(p)
            })?)
        }
        (kind, _) => AnyEstimator::with_overrides(kind, p, &config.sc2, &config.mac)?,
    };
    Ok(configured(p, descriptor, estimator)?)
}

/// A fragment ready for matching, and what it cost.
struct Described {
    fragment: CachedFragment,
    load_s: f64,
    preprocess_s: f64,
    describe_s: f64,
    cached: bool,
}

fn cache_key(
    config: &EvalConfig,
    fragment: &Fragment,
    p: &PipelineConfig,
    descriptor: &AnyDescriptor,
) -> String {
    let applied = fragment.t_applied.map(|t| format!("{:?}", matrix_rows(&t))).unwrap_or_default();
    format!(
        "v1|{}|{:?}|{}|{:?}|base_voxel_m={:?}|fpfh_factor={:?}|normal_radius_voxels={:?}|normals={:?}|{}",
        config.dataset.name(),
        // The whole source: a depth frame's intrinsics and scale change its points.
        fragment.source,
        applied,
        fragment.edits,
        p.base_voxel_m,
        p.fpfh_voxel_factor,
        p.normal_radius_voxels,
        p.normals_towards,
        descriptor.fingerprint()
    )
}

fn describe(
    fragment: &Fragment,
    config: &EvalConfig,
    p: &PipelineConfig,
    pipeline: &ConfigurablePipeline,
) -> crate::Result<Described> {
    let key = cache_key(config, fragment, p, &pipeline.extractor);
    // The viewpoint is the dataset's word, not a product of preparation: set on either path.
    let viewpoint = if config.free_space { fragment.viewpoint() } else { None };
    if let Some(mut hit) = cache::load(&config.cache_dir, &key) {
        hit.prepared.viewpoint = viewpoint;
        return Ok(Described {
            fragment: hit,
            load_s: 0.0,
            preprocess_s: 0.0,
            describe_s: 0.0,
            cached: true,
        });
    }
    let clock = Instant::now();
    let cloud = datasets::load_fragment(fragment)
        .with_context(|| format!("fragment {}", fragment.source.path().display()))?;
    let load_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let mut prepared = pipeline
        .prepare(&cloud, p)
        .with_context(|| format!("preparing fragment {}", fragment.id))?;
    prepared.viewpoint = viewpoint;
    let preprocess_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let descriptors = pipeline.describe(&prepared, p)?;
    let describe_s = clock.elapsed().as_secs_f64();
    let fragment = CachedFragment { prepared, descriptors };
    cache::store(&config.cache_dir, &key, &fragment)?;
    Ok(Described { fragment, load_s, preprocess_s, describe_s, cached: false })
}

fn positions_f64(cloud: &PointCloud) -> Vec<Point3<f64>> {
    (0..cloud.len()).map(|i| cloud.position_f64(i)).collect()
}

/// Evaluates one pair with `descriptor` (as [`AnyDescriptor::new`] loads it; rescaled here
/// to the pair's base voxel).
///
/// # Errors
/// If a fragment cannot be read or prepared, or a metric rejects its input (an empty cloud).
/// An estimator that fails, or gets too few matches, is a failed registration, not an error.
pub fn evaluate_pair(
    pair: &EvalPair,
    config: &EvalConfig,
    descriptor: &AnyDescriptor,
) -> crate::Result<PairResult> {
    let start = Instant::now();
    let p = pipeline_config(config, base_voxel(pair, config, descriptor)?);
    let perturbed;
    let pair = if config.perturbations.is_empty() {
        pair
    } else {
        let perturb = PerturbConfig { seed: config.seed, overlap_voxel_m: p.base_voxel_m };
        perturbed = perturb_pair(pair, &config.perturbations, &perturb)
            .with_context(|| format!("perturbing with {}", config.perturbation_label()))?;
        &perturbed
    };
    let pipeline = pipeline(config, &p, descriptor.at_base_voxel(&p)?)?;
    let src = describe(&pair.src, config, &p, &pipeline)?;
    let tgt = describe(&pair.tgt, config, &p, &pipeline)?;
    let (src_c, tgt_c) = (
        src.fragment.prepared.described(p.describe_at)?,
        tgt.fragment.prepared.described(p.describe_at)?,
    );
    let (src_pts, tgt_pts) = (positions_f64(src_c), positions_f64(tgt_c));

    let clock = Instant::now();
    let fmr_config = FmrConfig {
        num_points: config.num_points,
        inlier_threshold_m: config.tau1_m,
        seed: config.seed,
    };
    let stats = pair_match_stats(
        &src_pts,
        &src.fragment.descriptors,
        &tgt_pts,
        &tgt.fragment.descriptors,
        &pair.t_tgt_from_src,
        &fmr_config,
    )?;
    let fmr_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let matches = pipeline.match_described(
        (&src.fragment.prepared, &src.fragment.descriptors),
        (&tgt.fragment.prepared, &tgt.fragment.descriptors),
        &p,
    )?;
    let match_s = clock.elapsed().as_secs_f64();

    let found = estimate_and_refine(&pipeline, &matches, (&src, &tgt), &p, pair)?;
    let t_est = found.t_tgt_from_src;

    let errors = registration_errors(&t_est, &pair.t_tgt_from_src, &config.thresholds);
    let sample = sre_sample(&src_pts, config.num_points, config.seed);
    let sre = scaled_registration_error(&sample, &t_est, &pair.t_tgt_from_src)?;
    let rr_error = match (&pair.information, pair.consecutive) {
        (Some(info), false) => Some(information_error(&t_est, &pair.t_tgt_from_src, info)?),
        _ => None,
    };
    let times = StageTimes {
        load_s: src.load_s + tgt.load_s,
        preprocess_s: src.preprocess_s + tgt.preprocess_s,
        describe_s: src.describe_s + tgt.describe_s,
        fmr_s,
        match_s,
        estimate_s: found.estimate_s,
        refine_s: found.refine_s,
        total_s: start.elapsed().as_secs_f64(),
    };
    Ok(PairResult {
        scene: pair.scene.clone(),
        pair_id: pair.pair_id.clone(),
        src: pair.src.id.clone(),
        tgt: pair.tgt.id.clone(),
        consecutive: pair.consecutive,
        voxel_m: p.base_voxel_m,
        n_src: src_c.len(),
        n_tgt: tgt_c.len(),
        fmr_matches: stats.matches,
        fmr_inliers: stats.inliers,
        inlier_ratio: stats.inlier_ratio,
        n_correspondences: matches.len(),
        n_correspondence_inliers: Some(matches_within(
            &matches,
            &pair.t_tgt_from_src,
            config.tau1_m,
        )),
        n_inliers: found.n_inliers,
        valid: found.valid,
        t_tgt_from_src: matrix_rows(&t_est),
        rre_deg: errors.rre_deg,
        rte_m: errors.rte_m,
        success: errors.success,
        sre,
        rr_error,
        times,
        cached_descriptors: src.cached && tgt.cached,
        seen_in_training: false,
        verified: verified_candidates(&found, &matches, p.base_voxel_m, pair, config),
    })
}

/// What the estimator and the refiner found on one pair, and their times.
struct Found {
    t_tgt_from_src: Isometry3<f64>,
    valid: bool,
    n_inliers: usize,
    estimate_s: f64,
    refine_s: f64,
    /// Verification's refined hypotheses, in the estimator's order.
    candidates: Vec<msreg::Candidate>,
    /// The chosen one's position in `candidates`.
    chosen_candidate: Option<usize>,
}

/// `found`'s refined hypotheses against the pair's ground truth.
fn verified_candidates(
    found: &Found,
    matches: &msreg_geometry::MatchedPoints,
    voxel_m: f32,
    pair: &EvalPair,
    config: &EvalConfig,
) -> Vec<VerifiedCandidate> {
    let voxel_m = f64::from(voxel_m);
    found
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (h, r) = (&c.estimate, &c.refinement);
            let errors =
                registration_errors(&r.t_tgt_from_src, &pair.t_tgt_from_src, &config.thresholds);
            VerifiedCandidate {
                matches_within_voxel: c.matches_within_voxel,
                matches_within_2_voxels: matches_within(matches, &r.t_tgt_from_src, 2.0 * voxel_m),
                n_inliers: h.inliers.len(),
                fitness: r.fitness,
                inlier_rmse_m: r.inlier_rmse_m,
                rre_deg: errors.rre_deg,
                rte_m: errors.rte_m,
                success: errors.success,
                chosen: found.chosen_candidate == Some(i),
                free_space_seen: c.free_space.map(|f| f.seen),
                in_free_space: c.free_space.map(|f| f.in_free_space),
            }
        })
        .collect()
}

/// Estimation and refinement of one pair (verified when the configuration asks): an
/// estimator that fails, or gets too few matches, is a missed registration (`valid` false,
/// the identity), not an error; a failing refiner is.
fn estimate_and_refine(
    pipeline: &ConfigurablePipeline,
    matches: &msreg_geometry::MatchedPoints,
    (src, tgt): (&Described, &Described),
    p: &PipelineConfig,
    pair: &EvalPair,
) -> crate::Result<Found> {
    let clock = Instant::now();
    match pipeline.estimate_and_refine(matches, &src.fragment.prepared, &tgt.fragment.prepared, p) {
        Ok(found) => Ok(Found {
            t_tgt_from_src: found.t_tgt_from_src(),
            valid: found.valid,
            n_inliers: found.estimate.inliers.len(),
            estimate_s: found.estimate_s,
            refine_s: found.refine_s,
            candidates: found.candidates,
            chosen_candidate: found.chosen_candidate,
        }),
        // The estimator failing (too few matches, degenerate input) is a missed
        // registration; a refiner that fails or a configuration that cannot run is not.
        Err(msreg::Error::Stage { stage: "estimate", source }) => {
            tracing::debug!(scene = %pair.scene, pair = %pair.pair_id, "estimator: {source}");
            Ok(Found {
                t_tgt_from_src: Isometry3::identity(),
                valid: false,
                n_inliers: 0,
                estimate_s: clock.elapsed().as_secs_f64(),
                refine_s: 0.0,
                candidates: Vec::new(),
                chosen_candidate: None,
            })
        }
        Err(e) => Err(e.into()),
    }
}

/// The SRE's sample: `n` random source points (all when there are fewer), from its own seeded
/// generator.
fn sre_sample(points: &[Point3<f64>], n: usize, seed: u64) -> Vec<Point3<f64>> {
    if points.len() <= n {
        return points.to_vec();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5e5e);
    let mut ids = rand::seq::index::sample(&mut rng, points.len(), n).into_vec();
    ids.sort_unstable();
    ids.into_iter().map(|i| points[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition_the_positions() {
        let s = Shard::parse("2/3").unwrap();
        assert_eq!(s, Shard::new(2, 3).unwrap());
        let owned: Vec<usize> = (0..9).filter(|&i| s.contains(i)).collect();
        assert_eq!(owned, [2, 5, 8]);
        // Every position belongs to exactly one shard.
        for i in 0..20 {
            let owners = (0..3).filter(|&k| Shard::new(k, 3).unwrap().contains(i)).count();
            assert_eq!(owners, 1, "position {i}");
        }
        assert_eq!(Shard::parse(" 0 / 1 ").unwrap(), Shard::new(0, 1).unwrap());
        assert!(Shard::new(0, 0).is_err() && Shard::new(3, 3).is_err());
        for bad in ["3/3", "1/0", "1", "a/3", "1/b", "-1/3", ""] {
            let err = Shard::parse(bad).unwrap_err().to_string();
            assert!(err.contains("--shard"), "{bad}: {err}");
        }
    }
}
