//! `cargo xtask <command>`: msreg's command-line interface.
//!
//! Exit status: 0 on success, 1 when the estimator found no valid transform (or the demo
//! missed its accuracy bar, or an eval pair failed), 2 on bad input or usage, with the reason on stderr.
#![allow(clippy::print_stdout, clippy::print_stderr, reason = "a CLI reports on stdout and stderr")]

mod commands;

/// mimalloc keeps freed memory for reuse: training and the sparse-conv backward allocate and
/// free tens of megabytes per step, and glibc's malloc returns such blocks to the kernel each
/// time, so every step pays the page faults again (96 ms vs 156 ms for a 64-channel
/// forward + backward at 54k voxels on 2 threads).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay` in the mimalloc (v3) that libmimalloc-sys 0.1.49 builds: its
/// position in `mi_option_e` (`c_src/mimalloc/v3/include/mimalloc.h`). The sys crate does not
/// export it as a constant.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Tells mimalloc never to return freed pages to the kernel. Its default (purge after 10 ms)
/// still gives a training step's gigabytes of activations back between steps, and zeroing
/// the re-faulted pages was a quarter of a width-0.5 step (18.2 s → 14.0 s, 1 thread).
#[allow(unsafe_code, reason = "mimalloc's options are a C API")]
fn keep_freed_pages() {
    // SAFETY: `mi_option_set` only stores an integer in mimalloc's option table; it is not
    // thread-safe, so it runs first thing in `main`, before any other thread exists.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// msreg: point-cloud registration with learned multi-scale descriptors.
#[derive(Debug, Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Register two point clouds (PLY, PCD, XYZ/TXT/CSV, VTK, OFF/OBJ meshes).
    Register(commands::register::RegisterArgs),
    /// Register an embedded synthetic scan pair (and the real 3DMatch pair when
    /// ../shared/data exists), print the errors and write the clouds to target/demo/.
    Demo(commands::demo::DemoArgs),
    /// Run the paper's evaluation protocol on every pair of a dataset and print the
    /// per-scene table (FMR / SRE / RR / time).
    Eval(commands::eval::EvalArgs),
    /// Benchmarks against peer implementations, side by side in one run.
    Bench(commands::bench::BenchArgs),
    /// Write a few UDGE training pairs generated from a folder of scans as PLY files, the
    /// positives coloured.
    UdgePreview(commands::udge_preview::UdgePreviewArgs),
    /// Train MS-SVConv on UDGE pairs from unlabelled scans (or on synthetic shapes), with
    /// validation, checkpoints, --resume and a clean stop on Ctrl-C.
    Train(commands::train::TrainArgs),
    /// Pre-train MS-SVConv on synthetic shapes from a configs/pretrain/*.toml run file
    /// (resumable: --resume).
    Pretrain(commands::pretrain::PretrainArgs),
    /// Transfer a trained model to unlabelled scans with UDGE (no poses needed; resumable).
    Udge(commands::udge::UdgeArgs),
    /// Print a model configuration's (or model file's) architecture, parameter count and
    /// provenance.
    ModelInfo(commands::model_info::ModelInfoArgs),
    /// Regenerate the synthetic fixtures under fixtures/ (the golden tests check them).
    Fixtures,
}

fn main() -> ExitCode {
    keep_freed_pages();
    let cli = Cli::parse();
    let quiet = matches!(&cli.command, Command::Register(a) if a.json);
    init_logging(quiet);
    let result = match cli.command {
        Command::Register(args) => commands::register::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Eval(args) => commands::eval::run_command(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::Fixtures => commands::fixtures::run(),
        Command::ModelInfo(args) => commands::model_info::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::Pretrain(args) => commands::pretrain::run(&args),
        Command::Udge(args) => commands::udge::run(&args),
        Command::UdgePreview(args) => commands::udge_preview::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn init_logging(quiet: bool) {
    let default = if quiet { "warn" } else { "info" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}
