//! # msreg-udge
//!
//! Will hold the UDGE transforms (crops, periodic sampling, augmentation) and the training
//! pair sources behind `msreg_geometry::ports::PairSource`: pairs generated from unlabelled
//! scans, synthetic pre-training shapes, and supervised pairs with poses. Nothing is
//! implemented yet.
