//! The rotation-invariant point inputs of [`FpfhInput`]: each point's FPFH histogram,
//! computed from the points alone so that training and inference see the same values.
//!
//! The sparse convolutions see occupancy on an axis-aligned grid, which a rotation changes;
//! FPFH is built from angles between normals and is the same under any rigid motion as long
//! as the normals' signs do not depend on the frame, hence the consistent orientation
//! (propagated over the surface, each part facing its centroid).

use msreg_geometry::PointCloud;
use msreg_geometry::fpfh::{FPFH_DIM, FpfhConfig, compute_fpfh_with};
use msreg_geometry::neighbors::{KdTree3, Neighbor, Neighborhoods};
use msreg_geometry::normals::{NormalConfig, NormalOrientation, estimate_normals_with};
use msreg_geometry::voxel::{VoxelMode, voxelize};
use nalgebra::Point3;
use rayon::prelude::*;

use crate::config::FpfhInput;
use crate::error::{Error, Result};

/// Columns of an FPFH input row.
pub const FPFH_INPUT_DIM: usize = FPFH_DIM;
/// Neighbours per point in the normal-orientation graph (the pipeline's `consistent` rule).
const ORIENTATION_NEIGHBORS: usize = 10;
/// Neighbourhood cap of the normals and of FPFH (the classical recipe's).
const NORMAL_NEIGHBORS: usize = 30;
const FPFH_NEIGHBORS: usize = 100;
/// FPFH voxels blended per point with [`FpfhInput::interpolate`].
const BLEND_NEIGHBORS: usize = 4;

/// The FPFH input of every point of `points`: `points.len() × FPFH_INPUT_DIM` values, row
/// major, each row the histogram of the point's FPFH voxel (`input.grid_factor ×
/// finest_grid_m`; with `input.interpolate`, the blend of its 4 nearest voxels') mapped to
/// the unit sphere by the Hellinger map (square roots of the bins,
/// then L2-normalised), under which Euclidean distance compares histograms well. A voxel
/// without neighbours has a zero row.
///
/// # Errors
/// [`Error::Input`] for an empty cloud or a non-finite point; [`Error::Config`] for a
/// non-positive grid.
pub fn fpfh_input_rows(
    points: &[Point3<f32>],
    finest_grid_m: f64,
    input: &FpfhInput,
) -> Result<Vec<f32>> {
    rows_at(points, None, finest_grid_m, input)
}

/// The rows [`fpfh_input_rows`] gives the points `at` of `points` (indices; row `k` for
/// point `at[k]`), without computing the others': the histograms still come from the whole
/// cloud, so each row equals that point's row of [`fpfh_input_rows`].
///
/// # Errors
/// As [`fpfh_input_rows`]; [`Error::Input`] for an index past the cloud.
pub fn fpfh_input_rows_at(
    points: &[Point3<f32>],
    at: &[u32],
    finest_grid_m: f64,
    input: &FpfhInput,
) -> Result<Vec<f32>> {
    if let Some(&bad) = at.iter().find(|&&i| i as usize >= points.len()) {
        return Err(Error::Input(format!("point {bad} of a cloud of {}", points.len())));
    }
    rows_at(points, Some(at), finest_grid_m, input)
}

/// The rows of every point (`at` = `None`) or of the points `at`, which are in range.
fn rows_at(
    points: &[Point3<f32>],
    at: Option<&[u32]>,
    finest_grid_m: f64,
    input: &FpfhInput,
) -> Result<Vec<f32>> {
    if points.is_empty() {
        return Err(Error::Input("cannot compute FPFH inputs of an empty cloud".into()));
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::Input("a point has a non-finite coordinate".into()));
    }
    let voxel_m = (finest_grid_m * input.grid_factor) as f32;
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return Err(Error::Config(format!("FPFH input voxel {voxel_m} m is not positive")));
    }
    let voxelized = voxelize(&PointCloud::new(points.to_vec()), voxel_m, VoxelMode::Mean)?;
    let coarse = voxelized.cloud;
    let tree = KdTree3::new(coarse.positions())?;
    let normal_config = NormalConfig {
        radius_m: (input.normal_radius_voxels as f32) * voxel_m,
        max_neighbors: NORMAL_NEIGHBORS,
        orientation: NormalOrientation::Consistent { neighbors: ORIENTATION_NEIGHBORS },
    };
    let fpfh_config = FpfhConfig {
        radius_m: (input.feature_radius_voxels as f32) * voxel_m,
        max_neighbors: FPFH_NEIGHBORS,
    };
    // One search serves the normals, their orientation graph and FPFH.
    let neighborhoods = Neighborhoods::search(
        &tree,
        coarse.positions(),
        NORMAL_NEIGHBORS.max(FPFH_NEIGHBORS),
        normal_config.radius_m.max(fpfh_config.radius_m),
    )?;
    let normals = estimate_normals_with(&coarse, &tree, &neighborhoods, &normal_config)?;
    let histograms =
        compute_fpfh_with(&coarse.with_normals(normals)?, &neighborhoods, &fpfh_config)?;
    let voxel_rows: Vec<[f32; FPFH_INPUT_DIM]> =
        (0..histograms.len()).map(|v| hellinger(histograms.row(v))).collect();
    let row_of = |i: usize| {
        if input.interpolate {
            blend(&tree.nearest_k(&points[i], BLEND_NEIGHBORS), &voxel_rows, voxel_m)
        } else {
            voxel_rows[voxelized.point_to_voxel[i] as usize]
        }
    };
    Ok(match at {
        None => (0..points.len()).into_par_iter().flat_map_iter(row_of).collect(),
        Some(at) => at.par_iter().flat_map_iter(|&i| row_of(i as usize)).collect(),
    })
}

/// The inverse-distance blend of `neighbors`' rows, unit length (zero stays zero).
fn blend(
    neighbors: &[Neighbor],
    rows: &[[f32; FPFH_INPUT_DIM]],
    voxel_m: f32,
) -> [f32; FPFH_INPUT_DIM] {
    let mut out = [0f32; FPFH_INPUT_DIM];
    // The softening length keeps a point on a voxel centre from taking that row alone.
    let soft = 0.1 * voxel_m;
    for n in neighbors {
        let w = 1.0 / (n.distance_sq.sqrt() + soft);
        for (o, r) in out.iter_mut().zip(&rows[n.index as usize]) {
            *o += w * r;
        }
    }
    normalize_in_place(&mut out);
    out
}

/// Square roots of the (non-negative) bins, scaled to unit length; zero stays zero.
fn hellinger(histogram: &[f32]) -> [f32; FPFH_INPUT_DIM] {
    let mut row = [0f32; FPFH_INPUT_DIM];
    for (r, h) in row.iter_mut().zip(histogram) {
        *r = h.max(0.0).sqrt();
    }
    normalize_in_place(&mut row);
    row
}

/// Scales `row` to unit length; a zero row stays zero.
fn normalize_in_place(row: &mut [f32]) {
    let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
    if norm > 0.0 {
        row.iter_mut().for_each(|v| *v /= norm);
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Vector3};

    use super::*;

    /// A box corner: three walls meeting, sampled on a 1 cm lattice, jittered.
    fn corner() -> Vec<Point3<f32>> {
        let mut pts = Vec::new();
        let mut jitter = 0.0f32;
        for i in 0..40 {
            for j in 0..40 {
                jitter = (jitter * 7.3 + 0.37).fract();
                let (a, b) = (i as f32 * 0.01, j as f32 * 0.01 + jitter * 1e-3);
                pts.push(Point3::new(a, b, 0.0));
                pts.push(Point3::new(a, 0.0, b + 0.005));
                pts.push(Point3::new(0.0, a + 0.005, b));
            }
        }
        pts
    }

    #[test]
    fn rows_are_unit_or_zero_and_shared_within_a_voxel() {
        let pts = corner();
        let rows = fpfh_input_rows(&pts, 0.01, &FpfhInput::default()).unwrap();
        assert_eq!(rows.len(), pts.len() * FPFH_INPUT_DIM);
        for row in rows.chunks(FPFH_INPUT_DIM) {
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5 || norm == 0.0, "{norm}");
            assert!(row.iter().all(|v| *v >= 0.0));
        }
        // Corner points and wall-centre points differ: the histogram sees the geometry.
        let row = |i: usize| &rows[i * FPFH_INPUT_DIM..(i + 1) * FPFH_INPUT_DIM];
        let wall_centre = 3 * (20 * 40 + 20);
        let edge: f32 = row(0).iter().zip(row(wall_centre)).map(|(a, b)| (a - b).powi(2)).sum();
        assert!(edge > 1e-3, "{edge}");
    }

    #[test]
    fn invariant_to_a_rigid_motion() {
        // The voxel grid is axis-aligned, so a turned cloud falls into other voxels: compare
        // the rows point by point on average, not bit for bit.
        let pts = corner();
        let motion = Isometry3::new(Vector3::new(0.3, -0.2, 1.0), Vector3::new(0.5, -1.1, 0.7));
        let moved: Vec<_> = pts.iter().map(|p| motion * p).collect();
        let input = FpfhInput::default();
        let a = fpfh_input_rows(&pts, 0.01, &input).unwrap();
        let b = fpfh_input_rows(&moved, 0.01, &input).unwrap();
        let mean_dist = |x: &[f32], y: &[f32]| {
            x.chunks(FPFH_INPUT_DIM)
                .zip(y.chunks(FPFH_INPUT_DIM))
                .map(|(r, s)| r.iter().zip(s).map(|(u, v)| (u - v).powi(2)).sum::<f32>().sqrt())
                .sum::<f32>()
                / (x.len() / FPFH_INPUT_DIM) as f32
        };
        // Against a shuffled pairing, the same point's rows are far closer.
        let mut shifted = b.clone();
        shifted.rotate_left(FPFH_INPUT_DIM * 1600);
        let same = mean_dist(&a, &b);
        let other = mean_dist(&a, &shifted);
        assert!(same < 0.5 * other, "same point {same}, other point {other}");
    }

    #[test]
    fn interpolated_rows_are_unit_and_tell_neighbours_apart() {
        let pts = corner();
        let shared = fpfh_input_rows(&pts, 0.01, &FpfhInput::default()).unwrap();
        let input = FpfhInput { interpolate: true, ..FpfhInput::default() };
        let blended = fpfh_input_rows(&pts, 0.01, &input).unwrap();
        assert_eq!(blended.len(), shared.len());
        let distinct = |rows: &[f32]| {
            let mut seen: Vec<Vec<u32>> = rows
                .chunks(FPFH_INPUT_DIM)
                .map(|r| r.iter().map(|v| v.to_bits()).collect())
                .collect();
            seen.sort();
            seen.dedup();
            seen.len()
        };
        // One row per 2 cm voxel before; nearly one per point after.
        assert!(
            distinct(&blended) > 2 * distinct(&shared),
            "{} vs {}",
            distinct(&blended),
            distinct(&shared)
        );
        for row in blended.chunks(FPFH_INPUT_DIM) {
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5 || norm == 0.0, "{norm}");
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let input = FpfhInput::default();
        assert!(matches!(fpfh_input_rows(&[], 0.01, &input), Err(Error::Input(_))));
        let nan = [Point3::new(f32::NAN, 0.0, 0.0)];
        assert!(matches!(fpfh_input_rows(&nan, 0.01, &input), Err(Error::Input(_))));
        let one = [Point3::origin()];
        assert!(matches!(fpfh_input_rows(&one, 0.0, &input), Err(Error::Config(_))));
    }
}
