//! End-to-end tests of msreg; the tests themselves are in `e2e/`.
