//! Pairs per second from a 300k-point 3DMatch fragment with the 3DMatch preset (and, for
//! comparison, an ETH scan with the ETH preset), on one thread. Printed, not asserted (timings depend on the machine); run with
//! `cargo test --release -p msreg-udge --test it throughput -- --nocapture`.

use std::path::Path;
use std::time::Instant;

use msreg_udge::presets::{Preset, UdgeConfig};
use msreg_udge::sources::{Normalization, ScanOptions, SensorPosition, UnlabelledScans};

use crate::shared_data;

#[test]
fn threedmatch_pairs_per_second_on_one_thread() {
    if cfg!(debug_assertions) {
        println!("skipped: the throughput measurement runs in release builds only");
        return;
    }
    let Some(data) = shared_data() else { return };
    measure(
        "3DMatch preset, sun3d cloud_bin_2",
        &data.join("3dmatch/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_2.ply"),
        Preset::ThreeDMatch,
        SensorPosition::Unknown,
        20,
    );
    measure(
        "3DMatch preset, redkitchen cloud_bin_0",
        &data.join("3dmatch/7-scenes-redkitchen/cloud_bin_0.ply"),
        Preset::ThreeDMatch,
        SensorPosition::Unknown,
        20,
    );
    measure(
        "ETH preset, gazebo_summer Hokuyo_10",
        &data.join("eth/gazebo_summer/eth_gazebo_summer_Hokuyo_10.ply"),
        Preset::Eth,
        SensorPosition::Origin,
        10,
    );
}

fn measure(name: &str, file: &Path, preset: Preset, sensor: SensorPosition, n: u64) {
    let options = ScanOptions { sensor, normalization: Normalization::None, cache_scans: 1 };
    let source = UnlabelledScans::from_files(
        vec![file.to_path_buf()],
        UdgeConfig::preset(preset).unwrap(),
        options,
    )
    .unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let t = Instant::now();
        let base = source.base(0).unwrap();
        let load_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut positives = 0;
        let mut attempts = 0;
        for seed in 0..n {
            let out = source.synthesize(0, seed).unwrap();
            positives += out.pair.positives.len();
            attempts += out.attempts;
        }
        let s = t.elapsed().as_secs_f64();
        println!(
            "throughput: {name}, 1 thread: {:.1} pairs/s ({n} pairs in {s:.2} s; {:.0} \
             positives and {:.1} attempts per pair; base {} points after the pre-grid, loaded \
             and gridded once in {load_s:.2} s)",
            n as f64 / s,
            positives as f64 / n as f64,
            attempts as f64 / n as f64,
            base.len(),
        );
        assert!(positives > 0);
    });
}
