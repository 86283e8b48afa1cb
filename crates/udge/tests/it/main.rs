//! Integration tests of `msreg-udge`.
