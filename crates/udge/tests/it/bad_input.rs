//! Bad input gives errors, never a panic or an endless loop.

use msreg_geometry::PointCloud;
use msreg_geometry::ports::PairSource as _;
use msreg_io::write_ply;
use msreg_udge::Error;
use msreg_udge::pair::PairSynthesizer;
use msreg_udge::param::Scalar;
use msreg_udge::presets::{Preset, TransformSpec, UdgeConfig};
use msreg_udge::sources::{Normalization, ScanOptions, SensorPosition, UnlabelledScans};
use msreg_udge::tracked::TrackedCloud;
use nalgebra::Point3;
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;

use crate::temp_dir;

const OPTIONS: ScanOptions = ScanOptions {
    sensor: SensorPosition::Unknown,
    normalization: Normalization::None,
    cache_scans: 0,
};

fn grid_cloud(n: usize, step: f32) -> PointCloud {
    let mut pts = Vec::new();
    for i in 0..n {
        for j in 0..n {
            pts.push(Point3::new(i as f32 * step, j as f32 * step, 0.0));
        }
    }
    PointCloud::new(pts)
}

#[test]
fn empty_and_unreadable_inputs_are_errors() {
    let dir = temp_dir("bad-input");
    let config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    assert!(matches!(
        UnlabelledScans::from_dir(&dir, config.clone(), OPTIONS),
        Err(Error::NoData { .. })
    ));
    assert!(UnlabelledScans::from_files(vec![], config.clone(), OPTIONS).is_err());
    // A PLY with no vertex, and a text file that is not a cloud.
    write_ply(&dir.join("empty.ply"), &PointCloud::default()).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a point cloud\n").unwrap();
    let src = UnlabelledScans::from_dir(&dir, config.clone(), OPTIONS).unwrap();
    assert_eq!(src.len(), 2);
    for i in 0..2 {
        assert!(matches!(src.pair(i, 1), Err(Error::File(_))), "file {i}");
    }
    assert!(matches!(src.pair(2, 1), Err(Error::IndexOutOfRange { index: 2, len: 2 })));
    let synth = PairSynthesizer::new(config).unwrap();
    let empty = TrackedCloud::new(PointCloud::default()).unwrap();
    assert!(matches!(synth.prepare_base(empty), Err(Error::EmptyCloud { .. })));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_crop_that_leaves_nothing_ends_in_an_error() {
    // A dropout sphere far larger than the cloud removes everything on every attempt.
    let mut config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    config.crop = TransformSpec::FixedSphereDropout { radius_m: Scalar::Fixed(100.0) };
    config.pairs.max_attempts = 5;
    let synth = PairSynthesizer::new(config).unwrap();
    let base = synth
        .prepare_base(
            TrackedCloud::new(grid_cloud(30, 0.03)).unwrap().with_sensor(Point3::origin()),
        )
        .unwrap();
    let err = synth.synthesize(&base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap_err();
    assert!(matches!(err, Error::TooFewPairs { attempts: 5, best: 0, .. }), "{err}");
    // Without a sensor the dropout cannot run at all: an error at once, not 5 retries.
    let no_sensor = synth.prepare_base(TrackedCloud::new(grid_cloud(30, 0.03)).unwrap()).unwrap();
    assert!(matches!(
        synth.synthesize(&no_sensor, &mut ChaCha8Rng::seed_from_u64(1)),
        Err(Error::NoSensor { .. })
    ));
}

#[test]
fn impossible_min_points_ends_after_the_attempt_cap() {
    let mut config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    config.pairs.min_points = 10_000_000;
    config.pairs.max_attempts = 7;
    let synth = PairSynthesizer::new(config).unwrap();
    let base = synth.prepare_base(TrackedCloud::new(grid_cloud(40, 0.03)).unwrap()).unwrap();
    let t = std::time::Instant::now();
    let err = synth.synthesize(&base, &mut ChaCha8Rng::seed_from_u64(1)).unwrap_err();
    assert!(matches!(err, Error::TooFewPairs { attempts: 7, needed: 10_000_000, .. }), "{err}");
    assert!(t.elapsed().as_secs() < 10);
    // Points too far apart for any positive: best stays 0.
    let mut config = UdgeConfig::preset(Preset::ModelNet).unwrap();
    config.pre_grid = None;
    config.pairs.max_attempts = 3;
    let synth = PairSynthesizer::new(config).unwrap();
    let sparse = synth.prepare_base(TrackedCloud::new(grid_cloud(5, 0.3)).unwrap()).unwrap();
    assert!(matches!(
        synth.synthesize(&sparse, &mut ChaCha8Rng::seed_from_u64(1)),
        Err(Error::TooFewPairs { best: 0, .. })
    ));
}

#[test]
fn bad_config_values_are_rejected_with_the_field() {
    let mut config = UdgeConfig::preset(Preset::Tum).unwrap();
    config.pairs.block_radius_m = Scalar::uniform(2.0, 1.0);
    let err = PairSynthesizer::new(config).unwrap_err();
    assert!(err.to_string().contains("pairs.block_radius_m"), "{err}");
    let mut config = UdgeConfig::preset(Preset::Tum).unwrap();
    config.augment.push(TransformSpec::GridSampling {
        voxel_m: -1.0,
        mode: msreg_udge::transforms::GridMode::Last,
    });
    let err = PairSynthesizer::new(config).unwrap_err();
    assert!(err.to_string().contains("augment[5]"), "{err}");
}

#[test]
fn a_scan_that_makes_no_pair_is_named_in_the_error() {
    // A folder beside its pose file: the 4 × 4 matrix reads as a 4-point XYZ cloud, from
    // which no pair can be cut; the error says which file it was.
    let dir = temp_dir("pose-beside-scan");
    write_ply(&dir.join("scan.ply"), &grid_cloud(60, 0.02)).unwrap();
    std::fs::write(dir.join("T_pose.txt"), "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").unwrap();
    let src =
        UnlabelledScans::from_dir(&dir, UdgeConfig::preset(Preset::ModelNet).unwrap(), OPTIONS)
            .unwrap();
    let err = src.pair(0, 1).unwrap_err();
    assert!(matches!(&err, Error::Scan { path, .. } if path.ends_with("T_pose.txt")), "{err}");
    assert!(err.to_string().contains("T_pose.txt"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
