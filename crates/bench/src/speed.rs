//! Timing the classical recipe stage by stage, for `cargo xtask bench classical` (which runs
//! Open3D's on the same clouds beside it and prints both).

use std::time::Instant;

use msreg::{NormalsTowards, downsample_with_normals};
use msreg_geometry::fpfh::{FpfhConfig, compute_fpfh};
use msreg_geometry::matcher::{MatcherConfig, MutualMatcher};
use msreg_geometry::ports::{FeatureMatcher as _, Refiner as _, RobustEstimator as _};
use msreg_geometry::transform::{matrix_rows, rotation_error_deg, translation_error_m};
use msreg_geometry::{MatchedPoints, PointCloud};
use msreg_robust::{Icp, IcpConfig, Ransac, RansacConfig};

/// One timed run of the classical recipe and its errors against the ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassicalRun {
    /// Source points after the voxel grid.
    pub n_src: usize,
    /// Target points after the voxel grid.
    pub n_tgt: usize,
    /// Voxel grid, normals and FPFH of both clouds, seconds.
    pub preprocess_s: f64,
    /// Mutual matching, seconds.
    pub match_s: f64,
    /// RANSAC, seconds.
    pub ransac_s: f64,
    /// Point-to-plane ICP, seconds.
    pub icp_s: f64,
    /// RANSAC's rotation error, degrees.
    pub ransac_rre_deg: f64,
    /// RANSAC's translation error, metres.
    pub ransac_rte_m: f64,
    /// The rotation error after ICP, degrees.
    pub icp_rre_deg: f64,
    /// The translation error after ICP, metres.
    pub icp_rte_m: f64,
}

/// One run with Open3D's recipe (what `cargo xtask bench classical` times against Open3D's
/// own): normals from 2 voxels towards the origin, FPFH from 5, mutual matching, RANSAC
/// inliers within 1.5 voxels, ICP within 0.4 voxels on the same downsampled clouds.
///
/// # Errors
/// If a cloud is empty or a stage rejects its input.
pub fn classical_run(
    src: &PointCloud,
    tgt: &PointCloud,
    gt: &nalgebra::Isometry3<f64>,
    voxel_m: f32,
    seed: u64,
) -> crate::Result<ClassicalRun> {
    let clock = Instant::now();
    let fpfh = FpfhConfig::for_voxel(voxel_m);
    let prepare = |c: &PointCloud| -> crate::Result<(PointCloud, msreg_geometry::Descriptors)> {
        let down = downsample_with_normals(c, voxel_m, 2.0 * voxel_m, NormalsTowards::Origin)?;
        let d = compute_fpfh(&down, &fpfh)?;
        Ok((down, d))
    };
    let (a, b) = rayon::join(|| prepare(src), || prepare(tgt));
    let ((src_down, src_f), (tgt_down, tgt_f)) = (a?, b?);
    let preprocess_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let matcher = MutualMatcher::new(MatcherConfig { max_points: None, mutual: true, seed });
    let correspondences = matcher.match_features(&src_f, &tgt_f)?;
    let matches = MatchedPoints::from_correspondences(&src_down, &tgt_down, &correspondences)?;
    let match_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let distance_m = 1.5 * f64::from(voxel_m);
    let ransac = Ransac::new(RansacConfig {
        edge_length_ratio: Some(0.9),
        distance_check_m: Some(distance_m),
        seed,
        ..RansacConfig::open3d(distance_m)
    })?;
    let estimate = ransac.estimate(&matches)?;
    let ransac_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let icp = Icp::new(IcpConfig::point_to_plane(0.4 * f64::from(voxel_m)))?;
    let refined = icp.refine(&src_down, &tgt_down, &estimate.t_tgt_from_src)?;
    let icp_s = clock.elapsed().as_secs_f64();
    tracing::debug!(t = ?matrix_rows(&refined.t_tgt_from_src), "refined");
    Ok(ClassicalRun {
        n_src: src_down.len(),
        n_tgt: tgt_down.len(),
        preprocess_s,
        match_s,
        ransac_s,
        icp_s,
        ransac_rre_deg: rotation_error_deg(&estimate.t_tgt_from_src, gt),
        ransac_rte_m: translation_error_m(&estimate.t_tgt_from_src, gt),
        icp_rre_deg: rotation_error_deg(&refined.t_tgt_from_src, gt),
        icp_rte_m: translation_error_m(&refined.t_tgt_from_src, gt),
    })
}

#[cfg(test)]
mod tests {
    use msreg_geometry::synthetic::demo_pair;

    use super::*;

    #[test]
    fn the_timed_recipe_registers_the_demo_pair() {
        let pair = demo_pair(7).unwrap();
        let run = classical_run(&pair.src, &pair.tgt, &pair.t_tgt_from_src, 0.05, 0).unwrap();
        assert!(run.icp_rre_deg < 2.0 && run.icp_rte_m < 0.05, "{run:?}");
        assert!(run.n_src > 1000 && run.n_tgt > 1000, "{run:?}");
        for t in [run.preprocess_s, run.match_s, run.ransac_s, run.icp_s] {
            assert!(t >= 0.0 && t.is_finite());
        }
    }
}
