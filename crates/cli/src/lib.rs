//! # msreg-cli
//!
//! The user's commands — `register`, `eval`, `demo`, `model-info`, `udge-preview`, `train`,
//! `pretrain`, `udge`, `simulate-scans`, `scale-correction` — as one clap [`Command`] enum and [`run`], shared by the installable
//! `msreg` binary (`cargo install --path crates/cli`) and by `cargo xtask`, which adds the
//! repository's own tasks (benchmarks against peers, fixtures). Same flags, same JSON, same
//! exit codes through either.
//!
//! Exit status: 0 on success, 1 when the estimator found no valid transform (or the demo
//! missed its accuracy bar, or an eval pair failed), 2 on bad input or usage, with the
//! reason on stderr ([`exit_code`]).
#![allow(clippy::print_stdout, clippy::print_stderr, reason = "a CLI reports on stdout and stderr")]
#![allow(
    rustdoc::invalid_html_tags,
    reason = "the flags' doc comments are their --help text, where `<dataset>` is a placeholder"
)]

mod commands;

use std::process::ExitCode;

pub use commands::demo::DemoArgs;
pub use commands::eval::EvalArgs;
pub use commands::model_info::ModelInfoArgs;
pub use commands::pretrain::PretrainArgs;
pub use commands::register::RegisterArgs;
pub use commands::scale_correction::ScaleCorrectionArgs;
pub use commands::simulate_rooms::SimulateRoomsArgs;
pub use commands::simulate_scans::SimulateScansArgs;
pub use commands::train::TrainArgs;
pub use commands::udge::UdgeArgs;
pub use commands::udge_preview::UdgePreviewArgs;

/// The user's commands.
#[derive(Debug, clap::Subcommand)]
#[allow(clippy::large_enum_variant, reason = "parsed once per process")]
pub enum Command {
    /// Register two point clouds (PLY, PCD, XYZ/TXT/CSV, VTK, OFF/OBJ meshes).
    Register(RegisterArgs),
    /// Register an embedded synthetic scan pair (and the real 3DMatch pair when
    /// ../shared/data exists), print the errors and write the clouds to target/demo/.
    Demo(DemoArgs),
    /// Run the paper's evaluation protocol on every pair of a dataset and print the
    /// per-scene table (FMR / SRE / RR / time).
    Eval(EvalArgs),
    /// Write a few UDGE training pairs generated from a folder of scans as PLY files, the
    /// positives coloured.
    UdgePreview(UdgePreviewArgs),
    /// Train MS-SVConv on UDGE pairs from unlabelled scans (or on synthetic shapes), with
    /// validation, checkpoints, --resume and a clean stop on Ctrl-C.
    Train(TrainArgs),
    /// Pre-train MS-SVConv on synthetic shapes from a configs/pretrain/*.toml run file
    /// (resumable: --resume).
    Pretrain(PretrainArgs),
    /// Transfer a trained model to unlabelled scans with UDGE (no poses needed; resumable).
    Udge(UdgeArgs),
    /// Print a model configuration's (or model file's) architecture, parameter count and
    /// provenance.
    ModelInfo(ModelInfoArgs),
    /// Write turntable range scans of a mesh by a simulated depth camera, with their exact
    /// poses, as `eval --dataset scans` reads them.
    SimulateScans(SimulateScansArgs),
    /// Write pairs of distinct simulated depth scans of procedural furnished rooms, with
    /// their exact poses, as `eval --dataset scans` reads them.
    SimulateRooms(SimulateRoomsArgs),
    /// Write a model whose learned correction of its FPFH input is scaled toward the
    /// untrained input (0) or kept (1).
    ScaleCorrection(ScaleCorrectionArgs),
}

impl Command {
    /// Whether the command asked for machine-readable output only (`register --json`), so
    /// that logging stays at warnings.
    pub fn wants_quiet_log(&self) -> bool {
        matches!(self, Self::Register(a) if a.json)
    }
}

/// Runs `command`.
///
/// # Errors
/// Bad input or usage (a file that cannot be read, an invalid flag value): the caller
/// prints it and exits with 2 ([`exit_code`]).
pub fn run(command: &Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Register(args) => commands::register::run(args),
        Command::Demo(args) => commands::demo::run(args),
        Command::Eval(args) => commands::eval::run_command(args),
        Command::ModelInfo(args) => commands::model_info::run(args),
        Command::Train(args) => commands::train::run(args),
        Command::Pretrain(args) => commands::pretrain::run(args),
        Command::Udge(args) => commands::udge::run(args),
        Command::UdgePreview(args) => commands::udge_preview::run(args),
        Command::SimulateScans(args) => commands::simulate_scans::run(args),
        Command::SimulateRooms(args) => commands::simulate_rooms::run(args),
        Command::ScaleCorrection(args) => commands::scale_correction::run(args),
    }
}

/// The exit status of a command's result: its own code, or 2 with the error on stderr.
pub fn exit_code(result: anyhow::Result<ExitCode>) -> ExitCode {
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes, `: `-separated, each cause left out when the text so far
/// already says it (our error types print their source inline, as `path: reason`).
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

/// Logs to stderr at `RUST_LOG`'s level, else `info` (`warn` when `quiet`); does nothing if
/// the process already has a global subscriber.
pub fn init_logging(quiet: bool) {
    let default = if quiet { "warn" } else { "info" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init()
        .ok();
}

/// `mi_option_purge_delay` in the mimalloc (v3) that libmimalloc-sys 0.1.49 builds: its
/// position in `mi_option_e` (`c_src/mimalloc/v3/include/mimalloc.h`). The sys crate does not
/// export it as a constant.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Tells mimalloc never to return freed pages to the kernel, for a binary whose global
/// allocator is mimalloc (both of ours: training and the sparse-conv backward allocate and
/// free tens of megabytes per step, and glibc's malloc returns such blocks to the kernel each
/// time, 96 ms vs 156 ms for a 64-channel forward + backward at 54k voxels on 2 threads).
/// Its default (purge after 10 ms) still gives a training step's gigabytes of activations
/// back between steps, and zeroing the re-faulted pages was a quarter of a width-0.5 step
/// (18.2 s → 14.0 s, 1 thread).
///
/// # Safety
/// Call it first thing in `main`, before any other thread exists: `mi_option_set` writes
/// mimalloc's option table without synchronisation.
#[allow(unsafe_code, reason = "mimalloc's options are a C API")]
pub unsafe fn keep_freed_pages() {
    // SAFETY: `mi_option_set` only stores an integer in mimalloc's option table; the caller
    // guarantees no other thread runs yet.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}
