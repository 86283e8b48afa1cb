//! `msreg <command>`: the installable command (`cargo install --path crates/cli`); the same
//! commands as `cargo xtask`, without the repository's benchmarks and fixtures.

use std::process::ExitCode;

use clap::Parser;

/// mimalloc keeps freed memory for reuse (`msreg_cli::keep_freed_pages` says why).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// msreg: point-cloud registration with learned multi-scale descriptors.
#[derive(Debug, Parser)]
#[command(name = "msreg", version, about)]
struct Cli {
    #[command(subcommand)]
    command: msreg_cli::Command,
}

fn main() -> ExitCode {
    // SAFETY: first thing in `main`: no other thread exists yet.
    #[allow(unsafe_code, reason = "mimalloc's options are a C API")]
    unsafe {
        msreg_cli::keep_freed_pages();
    }
    let cli = Cli::parse();
    msreg_cli::init_logging(cli.command.wants_quiet_log());
    msreg_cli::exit_code(msreg_cli::run(&cli.command))
}
