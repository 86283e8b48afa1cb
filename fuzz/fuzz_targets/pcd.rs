//! Fuzz target: the PCD parser on arbitrary bytes must return `Ok` or `Err`, never
//! panic, hang or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use msreg_io::{Format, parse_cloud};

fuzz_target!(|data: &[u8]| {
    if let Ok((cloud, report)) = parse_cloud(data, Format::Pcd, "fuzz") {
        assert!(!cloud.is_empty());
        assert_eq!(report.points_read, cloud.len() + report.dropped_non_finite);
    }
});
