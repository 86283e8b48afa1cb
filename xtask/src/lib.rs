//! # xtask
//!
//! msreg's composition root: it wires the adapters of the other crates into the registration
//! pipeline ([`pipeline`]), runs the benchmarks ([`eval`]) and exposes it as the user's CLI (`cargo xtask <command>`, in
//! `main.rs`). Only this crate uses `anyhow`.

pub mod eval;
pub mod fixtures;
pub mod pipeline;
