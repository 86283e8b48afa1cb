//! Fuzz target: the PLY parser on arbitrary bytes must return `Ok` or `Err`, never
//! panic, hang or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use msreg_io::{Format, parse_cloud, parse_mesh};

fuzz_target!(|data: &[u8]| {
    if let Ok((cloud, report)) = parse_cloud(data, Format::Ply, "fuzz") {
        assert!(!cloud.is_empty());
        assert_eq!(report.points_read, cloud.len() + report.dropped_non_finite);
    }
    // The mesh path adds face parsing and index validation.
    let _ = parse_mesh(data, Format::Ply, "fuzz");
});
