//! `cargo xtask eval --dataset … --root DIR`: the paper's evaluation protocol on every pair
//! of a dataset, printing the per-scene table and writing the per-pair JSON lines, the
//! Markdown table and the comparison charts (SVG and PNG) of every method evaluated on the
//! same dataset folder (the engine is `msreg_bench::eval`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use msreg::{DescriptorChoice, DescriptorKind, EstimatorKind, NormalsTowards};
use msreg_bench::datasets::{Dataset, LoadOptions};
use msreg_bench::eval::plots::{Comparison, Method, methods_beside};
use msreg_bench::eval::sweep::{self, Sweep};
use msreg_bench::eval::{EvalConfig, Progress, Shard, Silent, merge, run_with};
use msreg_bench::metrics::SuccessThresholds;
use msreg_bench::perturb::Perturbation;
use msreg_bench::splits::Split;

use super::estimator_args::{MacArgs, Sc2Args};

/// Arguments of `eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The dataset family of --root.
    #[arg(long, value_enum)]
    dataset: DatasetArg,
    /// The dataset folder (for `pairs`, the folder the list's paths are relative to).
    #[arg(long)]
    root: PathBuf,
    /// `--dataset pairs`: the list file, lines `scene src tgt T_tgt_from_src.txt`.
    #[arg(long)]
    pairs: Option<PathBuf>,
    /// Descriptor.
    #[arg(long, value_enum, default_value_t = DescriptorKind::Fpfh)]
    descriptor: DescriptorKind,
    /// Weights of the learned descriptor (`--descriptor msvconv`).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Robust estimator.
    #[arg(long, value_enum, default_value_t = EstimatorKind::Ransac)]
    estimator: EstimatorKind,
    /// Random points per cloud for FMR and matching.
    #[arg(long, default_value_t = 5000)]
    points: usize,
    /// Base voxel in metres (default: 0.025 for 3DMatch / TUM / RGB-D, 0.04 for ETH, chosen
    /// from the data for scans and pair lists).
    #[arg(long)]
    voxel: Option<f32>,
    /// τ1: a match is an inlier within this distance under the ground truth, metres.
    #[arg(long, default_value_t = 0.1)]
    tau1: f64,
    /// τ2: a pair's features are recalled when its inlier ratio exceeds this.
    #[arg(long, default_value_t = 0.05)]
    tau2: f64,
    /// The τ2 values of the FMR plot (comma-separated; default 0, 0.01, …, 0.2).
    #[arg(long, value_delimiter = ',')]
    tau2_list: Option<Vec<f64>>,
    /// Success threshold on the rotation error, degrees (default: the dataset's).
    #[arg(long)]
    max_rre_deg: Option<f64>,
    /// Success threshold on the translation error, metres (default: the dataset's).
    #[arg(long)]
    max_rte_m: Option<f64>,
    /// Normal orientation (default: consistent over each surface, independent of the frame).
    #[arg(long, value_enum)]
    normals_towards: Option<NormalsTowards>,
    /// Refine with point-to-plane ICP (not part of the paper's protocol).
    #[arg(long)]
    refine: bool,
    /// Give the estimator the K nearest descriptors of every point in both directions (the
    /// 5000 most confident) instead of the mutual matches: more inliers at low overlap.
    #[arg(long, value_name = "K")]
    knn: Option<usize>,
    /// Verify the estimator's best K hypotheses on the dense clouds: each refined by ICP, the
    /// highest fitness wins, or with `--free-space` the sensors' free space decides (needs
    /// --refine; SC²-PCR and MAC offer several hypotheses, the others one).
    #[arg(long, value_name = "K", requires = "refine", value_parser = clap::value_parser!(u16).range(1..))]
    verify: Option<u16>,
    /// With `--verify`: give verification the sensor positions the dataset knows (3DMatch
    /// fragments, depth frames and scan folders whose `sensors.txt` says `origin` are in
    /// their sensors' frames; a pair list's `sensors=`), so that the best supported hypothesis that puts at most 5 % of the points
    /// where a sensor saw empty space wins.
    #[arg(long, requires = "verify")]
    free_space: bool,
    /// With `--free-space`: discount each hypothesis's support by (1 − its free-space
    /// fraction)^POWER instead of setting aside those above 5 %.
    #[arg(long, value_name = "POWER", requires = "free_space", value_parser = discount_power)]
    free_space_discount: Option<f64>,
    /// TEASER noise bound, metres (default: 0.1 scaled by voxel / 0.025).
    #[arg(long)]
    noise_bound: Option<f64>,
    /// SC²-PCR parameters (used with `--estimator sc2`).
    #[command(flatten)]
    sc2: Sc2Args,
    /// MAC parameters (used with `--estimator mac`).
    #[command(flatten)]
    mac: MacArgs,
    /// RGB-D and scans: pair frame k + gap with frame k.
    #[arg(long, default_value_t = 1)]
    frame_gap: usize,
    /// RGB-D and scans: step between pairs, frames.
    #[arg(long, default_value_t = 1)]
    frame_stride: usize,
    /// Fontana's benchmark: the `_local.txt` problems instead of `_global.txt`.
    #[arg(long)]
    local: bool,
    /// Pairs evaluated at the same time (default: half the threads, at least 1).
    #[arg(long)]
    jobs: Option<usize>,
    /// Evaluate only the first N pairs.
    #[arg(long)]
    max_pairs: Option<usize>,
    /// Evaluate only shard I of N (0-based): the pairs at positions I, I + N, I + 2N, … in
    /// dataset order, one machine each (bench/eval/slurm-array.sh, bench/eval/k8s-indexed-job.yaml);
    /// `--merge` joins the shards' --json files. Give each shard its own --json.
    #[arg(long, value_name = "I/N", conflicts_with_all = ["merge", "sweep"])]
    shard: Option<String>,
    /// Evaluate nothing: join the --json files of the shards of this run (the same flags,
    /// --shard aside) into its results, table and charts, as if it had run unsharded.
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with = "sweep")]
    merge: Vec<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Perturb every pair before it is evaluated, the ground truth following exactly
    /// (repeatable, applied in order): `so3` (uniform random rotation of the source about
    /// its centroid), `rotate:DEG`, `thin:KEEP`, `bands:K[:WIDTH_M]` (1 of K shells by
    /// distance from the sensor), `plane-bands:K[:WIDTH_M]`, `falloff:EXPONENT`,
    /// `noise:SIGMA_M`, `overlap:RATIO` (both clouds cropped). Seeded by --seed.
    #[arg(long, value_name = "SPEC")]
    perturb: Vec<String>,
    /// A split file (configs/splits/*.toml, its patterns relative to --data-root): refuse
    /// every pair with a cloud outside its `test` group or in the model's training data.
    #[arg(long)]
    split: Option<PathBuf>,
    /// The folder --split's patterns are relative to.
    #[arg(long, default_value = "../shared/data")]
    data_root: PathBuf,
    /// Evaluate once per level and chart the figures against the level, one line per method
    /// swept into the same --out: `rotation` (0-180 degrees), `density` (thin:0.3, bands:2-4),
    /// `overlap` (0.3-0.1), `noise`, or levels `none,SPEC[+SPEC],...`. Under --perturb.
    #[arg(long, value_name = "SWEEP")]
    sweep: Option<String>,
    /// Output folder: descriptor cache, default JSON / Markdown / SVG paths.
    #[arg(long, default_value = "target/eval")]
    out: PathBuf,
    /// Per-pair JSON lines (default OUT/<dataset>-<root>-<descriptor>-<estimator>.jsonl).
    #[arg(long)]
    json: Option<PathBuf>,
    /// The Markdown table (default OUT/<dataset>-<root>-<descriptor>-<estimator>.md).
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Folder of the comparison charts `<dataset>-<root>-{fmr,success,inliers}.{svg,png}` and
    /// table `<dataset>-<root>-methods.md`: every method with a results file in OUT for this
    /// dataset folder, one line, bar or row each (default OUT).
    #[arg(long)]
    plots: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DatasetArg {
    /// 3DMatch: scene folders with gt.log / gt.info.
    #[value(name = "3dmatch")]
    ThreeDMatch,
    /// 3DLoMatch: scene folders with gt_3DLoMatch.log / .info.
    #[value(name = "3dlomatch")]
    ThreeDLoMatch,
    /// ETH, Fontana et al.: <seq>_global.txt + PointCloud<k>.pcd.
    Eth,
    /// ETH 4 scenes (Gojcic et al.), 3DMatch-style.
    Eth4,
    /// TUM RGB-D: Fontana's PCD version or raw sequences.
    Tum,
    /// Redwood-style RGB-D folders with trajectory.log.
    Rgbd,
    /// Range scans with world poses (.conf, poses_world_from_scan.txt, pose list CSV).
    Scans,
    /// An explicit pair list (--pairs).
    Pairs,
}

fn config(args: &EvalArgs) -> anyhow::Result<EvalConfig> {
    let dataset = match args.dataset {
        DatasetArg::ThreeDMatch => Dataset::ThreeDMatch,
        DatasetArg::ThreeDLoMatch => Dataset::ThreeDLoMatch,
        DatasetArg::Eth => Dataset::Eth,
        DatasetArg::Eth4 => Dataset::Eth4,
        DatasetArg::Tum => Dataset::Tum,
        DatasetArg::Rgbd => Dataset::Rgbd,
        DatasetArg::Scans => Dataset::Scans,
        DatasetArg::Pairs => Dataset::Pairs,
    };
    let mut c = EvalConfig::paper(dataset, &args.root, args.estimator, &args.out);
    c.descriptor = match args.descriptor {
        DescriptorKind::Fpfh => DescriptorChoice::Fpfh,
        DescriptorKind::Msvconv => {
            DescriptorChoice::Msvconv { model: super::model_or_default(args.model.as_deref()) }
        }
    };
    c.load = LoadOptions {
        frame_gap: args.frame_gap,
        frame_stride: args.frame_stride,
        fontana_local: args.local,
        pair_list: args.pairs.clone(),
    };
    c.base_voxel_m = args.voxel;
    c.num_points = args.points;
    c.tau1_m = args.tau1;
    c.tau2 = args.tau2;
    if let Some(list) = &args.tau2_list {
        c.tau2_curve.clone_from(list);
    }
    let d = dataset.thresholds();
    c.thresholds = SuccessThresholds {
        rotation_deg: args.max_rre_deg.unwrap_or(d.rotation_deg),
        translation_m: args.max_rte_m.unwrap_or(d.translation_m),
    };
    if let Some(t) = args.normals_towards {
        c.normals_towards = t;
    }
    c.refine = args.refine;
    c.knn = args.knn;
    c.verify = args.verify.map(usize::from);
    c.free_space = args.free_space;
    c.free_space_rule =
        args.free_space_discount.map(|power| msreg::free_space::FreeSpaceRule::Discount { power });
    c.noise_bound_m = args.noise_bound;
    c.sc2 = args.sc2.overrides();
    c.mac = args.mac.overrides();
    c.seed = args.seed;
    c.perturbations = args
        .perturb
        .iter()
        .map(|p| Perturbation::parse(p))
        .collect::<Result<_, _>>()
        .context("--perturb")?;
    c.split = args.split.as_deref().map(|s| Split::load(s, &args.data_root)).transpose()?;
    c.jobs = args.jobs.unwrap_or_else(|| (rayon::current_num_threads() / 2).max(1));
    c.max_pairs = args.max_pairs;
    c.shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let stem = stem(&c);
    c.json_path = args.json.clone().unwrap_or_else(|| args.out.join(format!("{stem}.jsonl")));
    c.cache_dir = args.out.join("cache");
    Ok(c)
}

/// The part of a run's file names that names the data: `<dataset>-<root folder>-`.
fn data_prefix(c: &EvalConfig) -> String {
    let root = c.root.file_name().map_or_else(|| "root".into(), |n| n.to_string_lossy());
    format!("{}-{root}-", c.dataset.name())
}

/// The method part: `<descriptor label>-<estimator>[-icp]`.
fn method_label(c: &EvalConfig) -> String {
    let icp = if c.refine { "-icp" } else { "" };
    let knn = c.knn.map(|k| format!("-knn{k}")).unwrap_or_default();
    let verify = c.verify.map(|k| format!("-verify{k}")).unwrap_or_default();
    let verify = match (c.free_space, c.free_space_rule) {
        (false, _) => verify,
        (true, Some(msreg::free_space::FreeSpaceRule::Discount { power })) => {
            format!("{verify}-fs{power}")
        }
        (true, _) => format!("{verify}-fs"),
    };
    format!("{}{knn}-{}{verify}{icp}", c.descriptor.label(), c.estimator.name())
}

/// A progress bar on stderr, unless `--quiet`.
fn progress(args: &EvalArgs) -> Box<dyn Progress> {
    if args.quiet { Box::new(Silent) } else { Box::new(Bar(indicatif::ProgressBar::hidden())) }
}

/// `indicatif`'s bar behind the engine's [`Progress`].
struct Bar(indicatif::ProgressBar);

impl Progress for Bar {
    fn start(&self, pairs: usize) {
        self.0.set_length(pairs as u64);
        self.0.set_position(0);
        self.0.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} pairs  elapsed {elapsed_precise}  ETA {eta_precise}",
        ) {
            self.0.set_style(style);
        }
        self.0.reset_elapsed();
    }

    fn pair_done(&self) {
        self.0.inc(1);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// The default name of a run's files: `<dataset>-<root folder>-<method>`.
fn stem(c: &EvalConfig) -> String {
    data_prefix(c) + &method_label(c)
}

pub(crate) fn run_command(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let c = config(args)?;
    if let Some(spec) = &args.sweep {
        return run_sweep_command(args, &c, &Sweep::parse(spec)?);
    }
    let report = if args.merge.is_empty() {
        run_with(&c, progress(args).as_ref())?
    } else {
        merge(&c, &args.merge)?
    };
    let stem = stem(&c);
    let md_path = args.markdown.clone().unwrap_or_else(|| args.out.join(format!("{stem}.md")));
    if let Some(dir) = md_path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&md_path, &report.markdown)
        .with_context(|| format!("writing {}", md_path.display()))?;
    println!("{}", report.markdown);
    println!(
        "per-pair results: {} ({} resumed); table: {}",
        c.json_path.display(),
        report.resumed,
        md_path.display()
    );
    if !report.results.is_empty() {
        let prefix = data_prefix(&c);
        let mut methods = methods_beside(&args.out, &prefix, &c.json_path)?;
        methods.push(Method { label: method_label(&c), results: report.results.clone() });
        methods.sort_by(|a, b| a.label.cmp(&b.label));
        let title = prefix.trim_end_matches('-');
        let plots = args.plots.as_ref().unwrap_or(&args.out);
        let comparison = Comparison::new(methods, &report.summary_config)?;
        for (name, chart) in comparison.charts(title)? {
            let [svg, png] = chart.save(&plots.join(format!("{prefix}{name}")))?;
            println!("plot: {} and {}", svg.display(), png.display());
        }
        let table = plots.join(format!("{prefix}methods.md"));
        std::fs::write(&table, comparison.table())
            .with_context(|| format!("writing {}", table.display()))?;
        println!("every method on this folder: {}", table.display());
    }
    Ok(if report.summary.is_some() && report.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `--sweep`: every level evaluated, then the table and charts of every method swept into
/// the same folder.
fn run_sweep_command(args: &EvalArgs, c: &EvalConfig, sweep: &Sweep) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.json.is_none(),
        "--sweep writes one results file per level: leave out --json"
    );
    let prefix = data_prefix(c);
    let dir = sweep::sweep_dir(&args.out, &prefix, sweep);
    let mut method = method_label(c);
    if !c.perturbations.is_empty() {
        method = format!("{method}-{}", c.perturbation_label().replace([':', '+', '.'], "_"));
    }
    let mine = sweep::run_sweep(c, sweep, &dir, &method, progress(args).as_ref())?;
    let methods = sweep::gather(&dir)?;
    let table = sweep::table(sweep, &methods);
    println!("{table}");
    let stem = dir.display().to_string();
    std::fs::write(format!("{stem}.md"), &table).with_context(|| format!("writing {stem}.md"))?;
    let title = prefix.trim_end_matches('-');
    for (name, chart) in sweep::charts(sweep, &methods, title) {
        let [svg, png] = chart.save(Path::new(&format!("{stem}-{name}")))?;
        println!("plot: {} and {}", svg.display(), png.display());
    }
    println!("table: {stem}.md; per-level results under {}", dir.join(&method).display());
    let complete = mine.levels.iter().all(|l| l.failed == 0);
    Ok(if complete { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// A free-space discount's power: finite and not negative.
pub(crate) fn discount_power(text: &str) -> Result<f64, String> {
    let power: f64 = text.parse().map_err(|e| format!("{text}: {e}"))?;
    if power.is_finite() && power >= 0.0 {
        Ok(power)
    } else {
        Err(format!("{text}: the power must be finite and not negative"))
    }
}
