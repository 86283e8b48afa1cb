//! Fast Point Feature Histograms (Rusu et al., ICRA 2009), 33 bins, defined exactly as
//! Open3D's `compute_fpfh_feature` so that results compare one to one.
//!
//! For every point the simplified histogram (SPFH) bins the three Darboux-frame angles
//! (α, θ, φ in that block order, 11 bins each) of the pairs it forms with its neighbours; the FPFH adds to it the
//! neighbours' SPFHs weighted by `1 / d²` (squared distance, as Open3D does), each 11-bin block
//! normalised to sum 100.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::descriptors::Descriptors;
use crate::error::{Error, Result};
use crate::neighbors::{KdTree3, Neighbor, Neighborhoods};
use crate::ports::DescriptorExtractor;

/// Bins per angle.
const BINS: usize = 11;
/// Descriptor dimension: three angles × 11 bins.
pub const FPFH_DIM: usize = 3 * BINS;

/// Parameters of FPFH: the neighbourhood is the `max_neighbors` nearest points within
/// `radius_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FpfhConfig {
    /// Feature radius, metres.
    pub radius_m: f32,
    /// Largest neighbourhood.
    pub max_neighbors: usize,
}

impl FpfhConfig {
    /// Open3D's registration recipe: radius 5 voxels, 100 neighbours.
    pub fn for_voxel(voxel_m: f32) -> Self {
        Self { radius_m: 5.0 * voxel_m, max_neighbors: 100 }
    }
}

/// FPFH descriptors of every point of `cloud`, which must carry normals.
///
/// # Errors
/// [`Error::MissingAttribute`] without normals, [`Error::TooFewPoints`] for an empty cloud,
/// [`Error::InvalidParameter`] for a non-positive radius or neighbour count.
pub fn compute_fpfh(cloud: &PointCloud, config: &FpfhConfig) -> Result<Descriptors> {
    check_config(config)?;
    if cloud.normals().is_none() {
        return Err(Error::MissingAttribute { op: "compute_fpfh", attribute: "normals" });
    }
    let tree = KdTree3::new(cloud.positions())?;
    let neighborhoods =
        Neighborhoods::search(&tree, cloud.positions(), config.max_neighbors, config.radius_m)?;
    compute_fpfh_with(cloud, &neighborhoods, config)
}

/// [`compute_fpfh`] on neighbourhoods searched once for several consumers (the normals'
/// smaller ones, say): each point reads its neighbours within `config`'s bounds
/// ([`Neighborhoods::within`]). The same descriptors as [`compute_fpfh`] up to the order of
/// equidistant neighbours.
///
/// # Errors
/// As [`compute_fpfh`]; [`Error::InvalidParameter`] if `neighborhoods` does not cover
/// `config`'s bounds, [`Error::LengthMismatch`] if it was searched on another cloud.
pub fn compute_fpfh_with(
    cloud: &PointCloud,
    neighborhoods: &Neighborhoods,
    config: &FpfhConfig,
) -> Result<Descriptors> {
    check_config(config)?;
    if !neighborhoods.covers(config.max_neighbors, config.radius_m) {
        return Err(Error::InvalidParameter {
            op: "compute_fpfh",
            name: "neighborhoods",
            value: format!("{} within {} m", config.max_neighbors, config.radius_m),
            reason: "the shared search must cover FPFH's neighbourhood",
        });
    }
    if neighborhoods.len() != cloud.len() {
        return Err(Error::LengthMismatch {
            op: "compute_fpfh",
            what: "neighborhoods",
            got: neighborhoods.len(),
            expected: cloud.len(),
        });
    }
    let normals = cloud
        .normals()
        .ok_or(Error::MissingAttribute { op: "compute_fpfh", attribute: "normals" })?;
    let positions = cloud.positions();
    let neighbors_of = |i: usize| neighborhoods.within(i, config.max_neighbors, config.radius_m);

    let spfh: Vec<[f32; FPFH_DIM]> = (0..positions.len())
        .into_par_iter()
        .map(|i| spfh_of(i, neighbors_of(i), positions, normals))
        .collect();

    let data: Vec<f32> = (0..positions.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut feature = [0f32; FPFH_DIM];
            let mut block_sum = [0f32; 3];
            for &Neighbor { index: k, distance_sq: d2 } in neighbors_of(i) {
                if k as usize == i || d2 == 0.0 {
                    continue;
                }
                // Block by block, so that the divisions vectorise; the sums add in the same
                // order as bin by bin.
                let s = &spfh[k as usize];
                for ((f, s), sum) in
                    feature.chunks_exact_mut(BINS).zip(s.chunks_exact(BINS)).zip(&mut block_sum)
                {
                    let mut v = [0f32; BINS];
                    for (v, s) in v.iter_mut().zip(s) {
                        *v = s / d2;
                    }
                    for (f, v) in f.iter_mut().zip(&v) {
                        *f += v;
                    }
                    for v in v {
                        *sum += v;
                    }
                }
            }
            for (j, f) in feature.iter_mut().enumerate() {
                let sum = block_sum[j / BINS];
                if sum != 0.0 {
                    *f *= 100.0 / sum;
                }
                *f += spfh[i][j];
            }
            feature
        })
        .collect();
    Descriptors::new(FPFH_DIM, data)
}

fn check_config(config: &FpfhConfig) -> Result<()> {
    if !(config.radius_m.is_finite() && config.radius_m > 0.0) || config.max_neighbors == 0 {
        return Err(Error::InvalidParameter {
            op: "compute_fpfh",
            name: "radius_m / max_neighbors",
            value: format!("{} / {}", config.radius_m, config.max_neighbors),
            reason: "must be positive",
        });
    }
    Ok(())
}

fn spfh_of(
    i: usize,
    neighbors: &[Neighbor],
    positions: &[Point3<f32>],
    normals: &[Vector3<f32>],
) -> [f32; FPFH_DIM] {
    let mut h = [0f32; FPFH_DIM];
    let others = neighbors.iter().filter(|n| n.index as usize != i).count();
    if others == 0 {
        return h;
    }
    let increment = 100.0 / others as f32;
    for n in neighbors.iter().filter(|n| n.index as usize != i) {
        let k = n.index as usize;
        let Some([alpha, theta, phi]) =
            pair_features(&positions[i], &normals[i], &positions[k], &normals[k])
        else {
            // Coincident or degenerate pairs contribute to bin 0 in Open3D (features are 0).
            h[bin(0.0, -std::f32::consts::PI, std::f32::consts::PI)] += increment;
            h[BINS + bin(0.0, -1.0, 1.0)] += increment;
            h[2 * BINS + bin(0.0, -1.0, 1.0)] += increment;
            continue;
        };
        h[bin(alpha, -std::f32::consts::PI, std::f32::consts::PI)] += increment;
        h[BINS + bin(theta, -1.0, 1.0)] += increment;
        h[2 * BINS + bin(phi, -1.0, 1.0)] += increment;
    }
    h
}

fn bin(value: f32, lo: f32, hi: f32) -> usize {
    let b = (BINS as f32 * (value - lo) / (hi - lo)).floor();
    (b.max(0.0) as usize).min(BINS - 1)
}

/// The Darboux-frame features of a point pair in Open3D's block order: `α` (the angle of the
/// target normal in the frame, `atan2(w·n_t, u·n_t)`), `θ = v·n_t`, and `φ = u·d/‖d‖`, with
/// Open3D's choice of which point is the source (the one whose normal is closer to the
/// connecting line); `None` for coincident points or a normal parallel to the connecting line.
fn pair_features(
    p1: &Point3<f32>,
    n1: &Vector3<f32>,
    p2: &Point3<f32>,
    n2: &Vector3<f32>,
) -> Option<[f32; 3]> {
    let mut dp = p2 - p1;
    let dist = dp.norm();
    if dist == 0.0 {
        return None;
    }
    let angle1 = n1.dot(&dp) / dist;
    let angle2 = n2.dot(&dp) / dist;
    let (ns, nt, phi) = if angle1.abs().acos() > angle2.abs().acos() {
        dp = -dp;
        (n2, n1, -angle2)
    } else {
        (n1, n2, angle1)
    };
    let v = dp.cross(ns);
    let v_norm = v.norm();
    if v_norm == 0.0 {
        return None;
    }
    let v = v / v_norm;
    let w = ns.cross(&v);
    let theta = v.dot(nt);
    let alpha = w.dot(nt).atan2(ns.dot(nt));
    Some([alpha, theta, phi])
}

/// FPFH as a [`DescriptorExtractor`]: estimates nothing itself, so the cloud must already carry
/// normals (the registration pipeline estimates them during preprocessing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fpfh {
    config: FpfhConfig,
}

impl Fpfh {
    /// An extractor with these parameters.
    pub fn new(config: FpfhConfig) -> Self {
        Self { config }
    }

    /// Its parameters.
    pub fn config(&self) -> &FpfhConfig {
        &self.config
    }
}

impl DescriptorExtractor for Fpfh {
    type Error = Error;

    fn name(&self) -> &str {
        "fpfh"
    }

    fn describe(&self, cloud: &PointCloud) -> Result<Descriptors> {
        compute_fpfh(cloud, &self.config)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Isometry3;

    use super::*;
    use crate::normals::{NormalConfig, estimate_normals};

    /// Points on a sphere and a plane, jittered so that no two neighbour distances tie (ties
    /// make the 100-nearest set depend on rounding).
    fn scene() -> PointCloud {
        use rand::{Rng as _, SeedableRng as _};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut jitter = move || (rng.random::<f32>() - 0.5) * 0.004;
        let mut pts = Vec::new();
        for i in 0..25 {
            for j in 0..50 {
                let th = std::f32::consts::PI * (i as f32 + 0.5) / 25.0;
                let ph = 2.0 * std::f32::consts::PI * j as f32 / 50.0;
                let (th, ph) = (th + jitter(), ph + jitter());
                pts.push(Point3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * 0.3);
            }
        }
        for i in 0..40 {
            for j in 0..40 {
                pts.push(Point3::new(
                    i as f32 * 0.03 - 0.6 + jitter(),
                    j as f32 * 0.03 - 0.6 + jitter(),
                    -0.4,
                ));
            }
        }
        let c = PointCloud::new(pts);
        let tree = KdTree3::new(c.positions()).unwrap();
        let n = estimate_normals(&c, &tree, &NormalConfig::for_voxel(0.03)).unwrap();
        c.with_normals(n).unwrap()
    }

    #[test]
    fn blocks_sum_to_two_hundred() {
        // SPFH blocks sum to 100 and the normalised neighbour sum adds 100 more.
        let d = compute_fpfh(&scene(), &FpfhConfig::for_voxel(0.03)).unwrap();
        assert_eq!(d.dim(), 33);
        for i in (0..d.len()).step_by(97) {
            for b in 0..3 {
                let s: f32 = d.row(i)[b * 11..(b + 1) * 11].iter().sum();
                assert!((s - 200.0).abs() < 1e-2, "point {i} block {b}: {s}");
            }
        }
    }

    #[test]
    fn one_search_serves_the_normals_their_orientation_and_fpfh() {
        let bare = PointCloud::new(scene().positions().to_vec());
        let tree = KdTree3::new(bare.positions()).unwrap();
        let normal_config = NormalConfig {
            orientation: crate::normals::NormalOrientation::Consistent { neighbors: 10 },
            ..NormalConfig::for_voxel(0.03)
        };
        let cfg = FpfhConfig::for_voxel(0.03);
        let apart = estimate_normals(&bare, &tree, &normal_config).unwrap();
        let shared = Neighborhoods::search(&tree, bare.positions(), 100, cfg.radius_m).unwrap();
        let normals =
            crate::normals::estimate_normals_with(&bare, &tree, &shared, &normal_config).unwrap();
        // No two distances tie in the jittered scene, so the answers are the same bits.
        assert_eq!(normals, apart);
        let cloud = bare.with_normals(normals).unwrap();
        assert_eq!(
            compute_fpfh_with(&cloud, &shared, &cfg).unwrap(),
            compute_fpfh(&cloud, &cfg).unwrap()
        );
        // A search that does not cover the neighbourhood, or of another cloud, is refused.
        let small = Neighborhoods::search(&tree, cloud.positions(), 50, cfg.radius_m).unwrap();
        assert!(compute_fpfh_with(&cloud, &small, &cfg).is_err());
        let other = Neighborhoods::search(&tree, &cloud.positions()[..10], 100, 0.2).unwrap();
        assert!(compute_fpfh_with(&cloud, &other, &cfg).is_err());
        assert!(
            crate::normals::estimate_normals_with(&cloud, &tree, &other, &normal_config).is_err()
        );
    }

    #[test]
    fn invariant_to_rigid_motion() {
        let c = scene();
        let t = Isometry3::new(Vector3::new(3.0, -1.0, 2.0), Vector3::new(0.4, 1.2, -0.7));
        let cfg = FpfhConfig::for_voxel(0.03);
        let a = compute_fpfh(&c, &cfg).unwrap();
        let b = compute_fpfh(&c.transformed(&t), &cfg).unwrap();
        // A pair feature within rounding of a bin edge may switch bins after the motion, and
        // that SPFH change spreads to up to 100 neighbours' FPFH: small, local differences only.
        let mut worst_relative = 0f32;
        let mut total_l1 = 0f32;
        for i in 0..a.len() {
            let diff: f32 =
                a.row(i).iter().zip(b.row(i)).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
            let norm: f32 = a.row(i).iter().map(|x| x * x).sum::<f32>().sqrt();
            worst_relative = worst_relative.max(diff / norm);
            total_l1 += a.row(i).iter().zip(b.row(i)).map(|(x, y)| (x - y).abs()).sum::<f32>();
        }
        let mean_l1 = total_l1 / a.len() as f32;
        assert!(worst_relative < 0.05, "worst relative change {worst_relative}");
        assert!(mean_l1 < 0.1, "mean L1 change {mean_l1} (descriptors sum to 600)");
    }

    #[test]
    fn plane_points_share_a_histogram_and_differ_from_sphere_points() {
        let c = scene();
        let d = compute_fpfh(&c, &FpfhConfig::for_voxel(0.03)).unwrap();
        let dist = |a: &[f32], b: &[f32]| {
            a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
        };
        // Two plane points far from the sphere and the plane's edges, and a sphere point.
        let plane_a = 1250 + 8 * 40 + 8;
        let plane_b = 1250 + 9 * 40 + 7;
        let sphere = 12 * 50 + 7;
        assert!(dist(d.row(plane_a), d.row(plane_b)) < 1.0);
        assert!(dist(d.row(plane_a), d.row(sphere)) > 20.0);
    }

    #[test]
    fn hand_computed_pair_lands_in_open3ds_bins() {
        // p1 = 0 with n1 = z, p2 = x with n2 = (x + z)/√2. Open3D swaps source and target
        // (n2 is closer to the connecting line), giving α = π/4 → bin 6, θ = v·n_t = 0 →
        // bin 5 of block 2 (index 16), φ = −1/√2 → bin 1 of block 3 (index 23). Each point's
        // SPFH holds that one pair, so every FPFH is 100 (own) + 100 (neighbour) per block.
        let n2 = Vector3::new(1.0f32, 0.0, 1.0).normalize();
        let c = PointCloud::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)])
            .with_normals(vec![Vector3::z(), n2])
            .unwrap();
        let d = compute_fpfh(&c, &FpfhConfig { radius_m: 2.0, max_neighbors: 10 }).unwrap();
        for i in 0..2 {
            for (j, v) in d.row(i).iter().enumerate() {
                let expected = if [6, 16, 23].contains(&j) { 200.0 } else { 0.0 };
                assert!((v - expected).abs() < 1e-3, "point {i} bin {j}: {v}");
            }
        }
    }

    #[test]
    fn needs_normals() {
        let c = PointCloud::new(vec![Point3::origin(); 4]);
        assert!(matches!(
            compute_fpfh(&c, &FpfhConfig::for_voxel(0.1)),
            Err(Error::MissingAttribute { .. })
        ));
    }
}
