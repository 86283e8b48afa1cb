//! `cargo xtask <command>`: the user's commands of `msreg_cli` (the installable `msreg`
//! binary's, same flags and JSON) plus the repository's own tasks: benchmarks against peer
//! implementations and the fixtures generator.
//!
//! Exit status: 0 on success, 1 when the estimator found no valid transform (or the demo
//! missed its accuracy bar, or an eval pair failed), 2 on bad input or usage, with the reason on stderr.
#![allow(clippy::print_stdout, clippy::print_stderr, reason = "a CLI reports on stdout and stderr")]

mod commands;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// mimalloc keeps freed memory for reuse (`msreg_cli::keep_freed_pages` says why).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// msreg: point-cloud registration with learned multi-scale descriptors.
#[derive(Debug, Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
#[allow(clippy::large_enum_variant, reason = "parsed once per process")]
enum Command {
    #[command(flatten)]
    User(msreg_cli::Command),
    /// Benchmarks against peer implementations, side by side in one run.
    Bench(commands::bench::BenchArgs),
    /// Regenerate the synthetic fixtures under fixtures/ (the golden tests check them).
    Fixtures,
}

fn main() -> ExitCode {
    // SAFETY: first thing in `main`: no other thread exists yet.
    #[allow(unsafe_code, reason = "mimalloc's options are a C API")]
    unsafe {
        msreg_cli::keep_freed_pages();
    }
    let cli = Cli::parse();
    let quiet = matches!(&cli.command, Command::User(c) if c.wants_quiet_log());
    msreg_cli::init_logging(quiet);
    msreg_cli::exit_code(match &cli.command {
        Command::User(command) => msreg_cli::run(command),
        Command::Bench(args) => commands::bench::run(args),
        Command::Fixtures => commands::fixtures::run(),
    })
}
