//! `cargo xtask`: msreg's command-line interface and project tasks.

fn main() {}
