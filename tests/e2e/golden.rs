//! Golden tests on the committed synthetic fixtures (`fixtures/`, made by `cargo xtask
//! fixtures`): registration forward, inverse and by ICP from perturbed initial guesses, and
//! the rendered picture.

use std::path::PathBuf;

use msreg::{NormalsTowards, PipelineConfig, classical, downsample_with_normals};
use msreg_bench::fixtures::{SYNTHETIC_PAIR_VOXEL_M, synthetic_pair, synthetic_render};
use msreg_geometry::ports::Refiner as _;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use msreg_io::{read_cloud, read_transform};
use msreg_robust::{Icp, IcpConfig};
use nalgebra::{Isometry3, Vector3};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/synthetic-pair").join(name)
}

#[test]
fn committed_fixture_is_what_the_generator_makes() {
    let pair = synthetic_pair().unwrap();
    assert_eq!(read_cloud(&fixture("src.ply")).unwrap(), pair.src, "run `cargo xtask fixtures`");
    assert_eq!(read_cloud(&fixture("tgt.ply")).unwrap(), pair.tgt, "run `cargo xtask fixtures`");
    let t = read_transform(&fixture("T_tgt_from_src.txt")).unwrap();
    assert!(rotation_error_deg(&t, &pair.t_tgt_from_src) < 1e-9);
    assert!(translation_error_m(&t, &pair.t_tgt_from_src) < 1e-12);
}

/// The golden picture must match within antialiasing-free rounding noise: a broken camera,
/// projection, depth shading or colour mapping moves far more than 0.5 % of the pixels.
#[test]
fn render_matches_the_golden_image() {
    let golden = image::open(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/render/synthetic-pair.png"),
    )
    .unwrap()
    .to_rgb8();
    let got = synthetic_render().unwrap();
    assert_eq!(got.dimensions(), golden.dimensions());
    let differing = got
        .pixels()
        .zip(golden.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 8))
        .count();
    let total = (got.width() * got.height()) as usize;
    assert!(
        differing * 200 < total,
        "{differing} of {total} pixels differ (run `cargo xtask fixtures`)"
    );
}

#[test]
fn forward_and_inverse() {
    let src = read_cloud(&fixture("src.ply")).unwrap();
    let tgt = read_cloud(&fixture("tgt.ply")).unwrap();
    let gt = read_transform(&fixture("T_tgt_from_src.txt")).unwrap();
    let config = PipelineConfig::for_base_voxel(SYNTHETIC_PAIR_VOXEL_M, 3);
    let pipeline = classical(&config).unwrap();
    let forward = pipeline.run(&src, &tgt, &config).unwrap();
    assert!(forward.valid);
    let inverse = pipeline.run(&tgt, &src, &config).unwrap();
    assert!(inverse.valid);
    for (name, got, want) in
        [("forward", forward.t_tgt_from_src, gt), ("inverse", inverse.t_tgt_from_src, gt.inverse())]
    {
        let (r, t) = (rotation_error_deg(&got, &want), translation_error_m(&got, &want));
        assert!(r < 1.0 && t < 0.03, "{name}: {r:.3}°, {t:.4} m");
    }
}

#[test]
fn icp_converges_from_perturbed_guesses() {
    let voxel = SYNTHETIC_PAIR_VOXEL_M;
    let prepare = |name| {
        downsample_with_normals(
            &read_cloud(&fixture(name)).unwrap(),
            voxel,
            2.0 * voxel,
            NormalsTowards::Origin,
        )
        .unwrap()
    };
    let (src, tgt) = (prepare("src.ply"), prepare("tgt.ply"));
    let gt = read_transform(&fixture("T_tgt_from_src.txt")).unwrap();
    let icp = Icp::new(IcpConfig::point_to_plane(f64::from(3.0 * voxel))).unwrap();
    for (axis, angle_deg, shift_m) in
        [(Vector3::x(), 4.0, 0.05), (Vector3::y(), -3.0, -0.08), (Vector3::z(), 5.0, 0.06)]
    {
        let nudge = Isometry3::new(
            Vector3::new(shift_m, -shift_m, 0.5 * shift_m),
            axis * f64::to_radians(angle_deg),
        );
        let refined = icp.refine(&src, &tgt, &(nudge * gt)).unwrap();
        let (r, t) = (
            rotation_error_deg(&refined.t_tgt_from_src, &gt),
            translation_error_m(&refined.t_tgt_from_src, &gt),
        );
        assert!(r < 0.5 && t < 0.02, "from {angle_deg}° / {shift_m} m: {r:.3}°, {t:.4} m");
    }
}
