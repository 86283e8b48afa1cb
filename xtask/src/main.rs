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
    /// Regenerate the synthetic fixtures under fixtures/ (the golden tests check them).
    Fixtures,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let quiet = matches!(&cli.command, Command::Register(a) if a.json);
    init_logging(quiet);
    let result = match cli.command {
        Command::Register(args) => commands::register::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Eval(args) => commands::eval::run_command(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::Fixtures => commands::fixtures::run(),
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
