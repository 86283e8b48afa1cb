//! `cargo xtask bench model`: MS-SVConv descriptor extraction on a real 3DMatch fragment and
//! one training step (UDGE pairs from the same fragment), at each width and thread count,
//! side by side with the same network in PyTorch + spconv (`bench/peers/msvconv_torch.py`,
//! one thread: spconv's CPU path is wrong with two).
//!
//! Every case runs in its own child process so that its peak resident memory (`VmHWM`) is
//! its own; both sides read the very same points from files written here.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use msreg_geometry::PointCloud;
use msreg_geometry::ports::{DescriptorExtractor as _, PairSource as _, TrainingPair};
use msreg_geometry::voxel::{VoxelMode, voxelize};
use msreg_io::read_cloud;
use msreg_model::ModelConfig;
use msreg_model::params::count_parameters;
use msreg_model::trainer::{TrainConfig, Trainer};
use msreg_udge::presets::{Preset, UdgeConfig};
use msreg_udge::sources::{Normalization, ScanOptions, SensorPosition, UnlabelledScans};
use serde_json::json;

use super::project_root;

/// Arguments of `bench model`.
#[derive(Debug, Args)]
pub(crate) struct ModelBenchArgs {
    /// The fragment (default: 3DMatch redkitchen cloud_bin_0 under ../shared/data).
    #[arg(long)]
    fragment: Option<PathBuf>,
    /// Width multipliers of the model (1.0 is the paper's network).
    #[arg(long, num_args = 1.., default_values_t = [1.0, 0.5])]
    widths: Vec<f64>,
    /// Grids of the three heads, metres.
    #[arg(long, num_args = 1.., default_values_t = [0.02, 0.04, 0.08])]
    grids: Vec<f64>,
    /// Thread counts for our side.
    #[arg(long, num_args = 1.., default_values_t = [1, 2])]
    threads: Vec<usize>,
    /// Pairs of the training batch.
    #[arg(long, default_value_t = 4)]
    pairs: usize,
    /// Timed repetitions per case (after one warm-up); medians are reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Which cases.
    #[arg(long, value_enum, num_args = 1.., default_values_t = [Case::Forward, Case::Train])]
    cases: Vec<Case>,
    /// Also run the PyTorch + spconv peer (1 thread).
    #[arg(long)]
    peers: bool,
    /// Where the shared input files go.
    #[arg(long, default_value = "target/bench-model")]
    dir: PathBuf,
    /// Internal: run one case in this process and print its JSON.
    #[arg(long, hide = true)]
    worker: bool,
    /// Internal: the worker's width.
    #[arg(long, hide = true, default_value_t = 1.0)]
    width: f64,
    /// Internal: the worker's case.
    #[arg(long, hide = true, value_enum, default_value_t = Case::Forward)]
    case: Case,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Case {
    /// Descriptors of the whole fragment, evaluation mode.
    Forward,
    /// One optimiser step on a batch of UDGE pairs (forward of sources and targets, loss,
    /// backward, SGD).
    Train,
}

impl Case {
    fn name(self) -> &'static str {
        match self {
            Self::Forward => "forward",
            Self::Train => "train",
        }
    }
}

pub(crate) fn run(args: &ModelBenchArgs) -> anyhow::Result<ExitCode> {
    if args.worker {
        return worker(args);
    }
    anyhow::ensure!(args.repeats > 0 && args.pairs > 0, "--repeats and --pairs must be positive");
    let root = project_root();
    let fragment = args
        .fragment
        .clone()
        .unwrap_or_else(|| root.join("../shared/data/3dmatch/7-scenes-redkitchen/cloud_bin_0.ply"));
    let dir = if args.dir.is_absolute() { args.dir.clone() } else { root.join(&args.dir) };
    let inputs = write_inputs(&fragment, &dir, args)?;
    let exe = std::env::current_exe()?;
    let mut ours = Vec::new();
    let mut peers = Vec::new();
    for &case in &args.cases {
        for &width in &args.widths {
            for &threads in &args.threads {
                eprintln!("ours: {} width {width} threads {threads}", case.name());
                let mut cmd = Command::new(&exe);
                cmd.args(["bench", "model", "--worker", "--case", case.name()])
                    .args(["--width", &width.to_string(), "--repeats", &args.repeats.to_string()])
                    .args(["--pairs", &args.pairs.to_string(), "--dir"])
                    .arg(&dir)
                    .arg("--grids")
                    .args(args.grids.iter().map(f64::to_string))
                    .env("RAYON_NUM_THREADS", threads.to_string())
                    .env("CANDLE_NUM_THREADS", threads.to_string());
                ours.push(child_json(&mut cmd, "our worker")?);
            }
            if args.peers {
                eprintln!("peer: {} width {width} threads 1", case.name());
                let mut cmd = Command::new("python3");
                cmd.arg(root.join("bench/peers/msvconv_torch.py"))
                    .args(["--dir"])
                    .arg(&dir)
                    .args(["--case", case.name(), "--width", &width.to_string()])
                    .args(["--repeats", &args.repeats.to_string()])
                    .args(["--pairs", &args.pairs.to_string(), "--threads", "1", "--grids"])
                    .args(args.grids.iter().map(f64::to_string))
                    .env("OMP_NUM_THREADS", "1")
                    .env("MKL_NUM_THREADS", "1");
                peers.push(child_json(
                    &mut cmd,
                    "the PyTorch + spconv peer (pip install torch spconv)",
                )?);
            }
        }
    }
    let ratios: Vec<serde_json::Value> = ours
        .iter()
        .filter_map(|o| {
            let peer = peers.iter().find(|p| p["case"] == o["case"] && p["width"] == o["width"])?;
            let (po, pp) = (o["median_s"].as_f64()?, peer["median_s"].as_f64()?);
            Some(json!({
                "case": o["case"], "width": o["width"], "our_threads": o["threads"],
                "peer_threads": 1, "speedup_vs_peer": pp / po,
                "our_peak_rss_mib": o["peak_rss_mib"], "peer_peak_rss_mib": peer["peak_rss_mib"],
            }))
        })
        .collect();
    let report = json!({
        "fragment": fragment.display().to_string(),
        "inputs": inputs,
        "uptime": uptime(),
        "ours": ours,
        "peers": peers,
        "ratios": ratios,
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

fn child_json(cmd: &mut Command, what: &str) -> anyhow::Result<serde_json::Value> {
    let output = cmd.output().with_context(|| format!("running {what}"))?;
    anyhow::ensure!(
        output.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8_lossy(&output.stdout);
    let line = text.lines().rev().find(|l| l.starts_with('{')).unwrap_or_default();
    serde_json::from_str(line).with_context(|| format!("parsing the JSON of {what}: {text}"))
}

/// The fragment grid-sampled at the finest grid (as the reference's `first_subsampling` does
/// before the network) and `pairs` UDGE pairs (3DMatch preset) made from the raw fragment.
fn write_inputs(
    fragment: &Path,
    dir: &Path,
    args: &ModelBenchArgs,
) -> anyhow::Result<serde_json::Value> {
    anyhow::ensure!(
        fragment.exists(),
        "{} not found (the benchmark reads ../shared/data; pass --fragment FILE)",
        fragment.display()
    );
    std::fs::create_dir_all(dir)?;
    let cloud = read_cloud(fragment)?;
    let sampled = voxelize(&cloud, args.grids[0] as f32, VoxelMode::Representative)?.cloud;
    write_xyz(&dir.join("cloud.xyz"), &sampled)?;
    let options = ScanOptions {
        sensor: SensorPosition::Origin,
        normalization: Normalization::None,
        cache_scans: 1,
    };
    let source = UnlabelledScans::from_files(
        vec![fragment.to_path_buf()],
        UdgeConfig::preset(Preset::ThreeDMatch)?,
        options,
    )?;
    let mut pair_points = Vec::new();
    for k in 0..args.pairs {
        let pair = source.pair(0, k as u64)?;
        write_xyz(&dir.join(format!("pair{k}_src.xyz")), &pair.src)?;
        write_xyz(&dir.join(format!("pair{k}_tgt.xyz")), &pair.tgt)?;
        let mut f =
            std::io::BufWriter::new(std::fs::File::create(dir.join(format!("pair{k}_pos.txt")))?);
        for c in &pair.positives {
            writeln!(f, "{} {}", c.src, c.tgt)?;
        }
        f.flush()?;
        pair_points.push(json!([pair.src.len(), pair.tgt.len(), pair.positives.len()]));
    }
    Ok(json!({
        "fragment_points": cloud.len(),
        "sampled_points": sampled.len(),
        "pairs_src_tgt_positives": pair_points,
    }))
}

fn write_xyz(path: &Path, cloud: &PointCloud) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    for p in cloud.positions() {
        // Nine significant digits round-trip an f32 exactly, so both sides see the same points.
        writeln!(f, "{:.9e} {:.9e} {:.9e}", p.x, p.y, p.z)?;
    }
    f.flush()?;
    Ok(())
}

fn read_pair(dir: &Path, k: usize) -> anyhow::Result<TrainingPair> {
    let src = read_cloud(&dir.join(format!("pair{k}_src.xyz")))?;
    let tgt = read_cloud(&dir.join(format!("pair{k}_tgt.xyz")))?;
    let text = std::fs::read_to_string(dir.join(format!("pair{k}_pos.txt")))?;
    let positives = text
        .lines()
        .map(|l| {
            let mut it = l.split_whitespace().map(str::parse::<u32>);
            match (it.next(), it.next()) {
                (Some(Ok(src)), Some(Ok(tgt))) => Ok(msreg_geometry::Correspondence { src, tgt }),
                _ => anyhow::bail!("bad positive line {l:?}"),
            }
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(TrainingPair { src, tgt, positives, t_tgt_from_src: None })
}

/// A [`PairSource`](msreg_geometry::ports::PairSource) over fixed pairs.
struct FixedPairs(Vec<TrainingPair>);

impl msreg_geometry::ports::PairSource for FixedPairs {
    type Error = std::convert::Infallible;
    fn len(&self) -> usize {
        self.0.len()
    }
    fn pair(&self, index: usize, _: u64) -> Result<TrainingPair, Self::Error> {
        Ok(self.0[index].clone())
    }
}

fn worker(args: &ModelBenchArgs) -> anyhow::Result<ExitCode> {
    let config = ModelConfig {
        name: format!("bench-w{}", args.width),
        grid_sizes_m: args.grids.clone(),
        shared_weights: true,
        width: args.width,
        descriptor_dim: 32,
        fpfh_input: None,
    };
    let threads = rayon::current_num_threads();
    let (times, points, params) = match args.case {
        Case::Forward => {
            let cloud = read_cloud(&args.dir.join("cloud.xyz"))?;
            let trainer = Trainer::new(&config, TrainConfig::from_scratch(0, 0))?;
            let params = count_parameters(trainer.varmap());
            // Inference runs on plain tensors, as a loaded model file does.
            let path = args.dir.join(format!("random-w{}.safetensors", args.width));
            trainer.save_model(&path)?;
            drop(trainer);
            let (extractor, _) = msreg_model::MsSvConvExtractor::from_file(&path)?;
            extractor.describe(&cloud)?;
            let times = (0..args.repeats)
                .map(|_| {
                    let t = Instant::now();
                    extractor.describe(&cloud).map(|_| t.elapsed().as_secs_f64())
                })
                .collect::<Result<Vec<_>, _>>()?;
            (times, cloud.len(), params)
        }
        Case::Train => {
            let pairs = (0..args.pairs)
                .map(|k| read_pair(&args.dir, k))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let points = pairs.iter().map(|p| p.src.len() + p.tgt.len()).sum();
            let source = FixedPairs(pairs);
            let steps = args.repeats as u64 + 1;
            let train_config =
                TrainConfig { batch_pairs: args.pairs, ..TrainConfig::from_scratch(steps, 0) };
            let mut trainer = Trainer::new(&config, train_config)?;
            let params = count_parameters(trainer.varmap());
            let mut times = Vec::new();
            trainer.run(&source, &[], None, &AtomicBool::new(false), &mut |e| {
                if let msreg_model::trainer::TrainEvent::Step(s) = e {
                    times.push(args.pairs as f64 / s.pairs_per_s);
                }
            })?;
            times.remove(0); // warm-up
            (times, points, params)
        }
    };
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    // Python's statistics.median (the peer's): the mean of the middle two for an even count.
    let mid = sorted.len() / 2;
    let median =
        if sorted.len() % 2 == 0 { (sorted[mid - 1] + sorted[mid]) / 2.0 } else { sorted[mid] };
    println!(
        "{}",
        json!({
            "engine": "msreg", "case": args.case.name(), "width": args.width,
            "grids_m": args.grids, "threads": threads, "params": params, "points": points,
            "median_s": median, "times_s": times, "peak_rss_mib": peak_rss_mib(),
        })
    );
    Ok(ExitCode::SUCCESS)
}

/// Peak resident set of this process (`VmHWM`), MiB; NaN where /proc is unavailable.
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|kb| kb.parse::<f64>().ok()))
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn uptime() -> String {
    Command::new("uptime")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}
