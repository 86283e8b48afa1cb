//! # msreg-robust
//!
//! Robust estimators and refiners that implement the ports of `msreg-geometry`.
