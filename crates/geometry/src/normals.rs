//! Surface normals by principal component analysis of each point's neighbourhood.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::neighbors::{KdTree3, Neighbor, Neighborhoods};

/// How the sign of each normal is chosen; PCA alone leaves it arbitrary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalOrientation {
    /// Every normal points towards this point (the sensor position in the cloud's frame).
    TowardsViewpoint(Point3<f32>),
    /// Every normal points towards the cloud's centroid. Unlike a fixed viewpoint this moves
    /// with the cloud, so two scans related by any rigid motion get consistently oriented
    /// normals: the default for registration.
    TowardsCentroid,
    /// Orientations propagated over the surface (a minimum spanning tree of the k-nearest
    /// neighbour graph, Hoppe et al. 1992) so that neighbours agree, then each connected part
    /// turned so that most of its normals face the centroid. Frame-independent like
    /// [`NormalOrientation::TowardsCentroid`], without its flips where a surface runs past
    /// the centroid's direction (a wall beside a table top, a scan that wraps around).
    Consistent {
        /// Neighbours per point in the propagation graph.
        neighbors: usize,
    },
}

/// Parameters of [`estimate_normals`]: the neighbourhood is the `max_neighbors` nearest points
/// within `radius_m` (Open3D's hybrid search).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalConfig {
    /// Search radius, metres.
    pub radius_m: f32,
    /// Largest neighbourhood.
    pub max_neighbors: usize,
    /// Sign convention.
    pub orientation: NormalOrientation,
}

impl NormalConfig {
    /// Open3D's registration recipe: radius 2 voxels, 30 neighbours, oriented to the centroid.
    pub fn for_voxel(voxel_m: f32) -> Self {
        Self {
            radius_m: 2.0 * voxel_m,
            max_neighbors: 30,
            orientation: NormalOrientation::TowardsCentroid,
        }
    }
}

/// Unit normals for every point of `cloud`, using `tree` (built on the same cloud).
///
/// A point with fewer than three neighbours gets the normal `+z` rotated into the orientation
/// convention: there is no surface to fit, and a finite value keeps FPFH defined.
///
/// # Errors
/// [`Error::InvalidParameter`] for a non-positive radius or neighbour count,
/// [`Error::LengthMismatch`] if `tree` was built on another cloud.
pub fn estimate_normals(
    cloud: &PointCloud,
    tree: &KdTree3,
    config: &NormalConfig,
) -> Result<Vec<Vector3<f32>>> {
    check_config(config)?;
    let neighborhoods =
        Neighborhoods::search(tree, cloud.positions(), config.max_neighbors, config.radius_m)?;
    estimate_normals_with(cloud, tree, &neighborhoods, config)
}

/// [`estimate_normals`] on neighbourhoods searched once for several consumers (FPFH's
/// larger ones, say): each point's fit reads its neighbours within `config`'s bounds
/// ([`Neighborhoods::within`]), and the orientation graph its nearest, searching `tree` only
/// for a point whose list is shorter than the graph's degree. The same normals as
/// [`estimate_normals`] up to the order of equidistant neighbours.
///
/// # Errors
/// As [`estimate_normals`]; [`Error::InvalidParameter`] if `neighborhoods` does not cover
/// `config`'s bounds, [`Error::LengthMismatch`] if it was searched on another cloud.
pub fn estimate_normals_with(
    cloud: &PointCloud,
    tree: &KdTree3,
    neighborhoods: &Neighborhoods,
    config: &NormalConfig,
) -> Result<Vec<Vector3<f32>>> {
    check_config(config)?;
    if !neighborhoods.covers(config.max_neighbors, config.radius_m) {
        return Err(Error::InvalidParameter {
            op: "estimate_normals",
            name: "neighborhoods",
            value: format!("{} within {} m", config.max_neighbors, config.radius_m),
            reason: "the shared search must cover the normals' neighbourhood",
        });
    }
    for (what, len) in [("tree", tree.len()), ("neighborhoods", neighborhoods.len())] {
        if len != cloud.len() {
            return Err(Error::LengthMismatch {
                op: "estimate_normals",
                what,
                got: len,
                expected: cloud.len(),
            });
        }
    }
    let centroid = cloud.centroid().map(|c| c.cast::<f32>()).unwrap_or_else(Point3::origin);
    let viewpoint = match config.orientation {
        NormalOrientation::TowardsViewpoint(v) => v,
        NormalOrientation::TowardsCentroid | NormalOrientation::Consistent { .. } => centroid,
    };
    let positions = cloud.positions();
    let mut normals: Vec<Vector3<f32>> = positions
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let neighbors = neighborhoods.within(i, config.max_neighbors, config.radius_m);
            let n = if neighbors.len() < 3 {
                Vector3::z()
            } else {
                pca_normal(neighbors.iter().map(|nb| &positions[nb.index as usize]))
            };
            if n.dot(&(viewpoint - p)) < 0.0 { -n } else { n }
        })
        .collect();
    if let NormalOrientation::Consistent { neighbors } = config.orientation {
        orient_consistently(positions, &mut normals, tree, neighborhoods, neighbors, centroid)?;
    }
    Ok(normals)
}

fn check_config(config: &NormalConfig) -> Result<()> {
    if !(config.radius_m.is_finite() && config.radius_m > 0.0) || config.max_neighbors == 0 {
        return Err(Error::InvalidParameter {
            op: "estimate_normals",
            name: "radius_m / max_neighbors",
            value: format!("{} / {}", config.radius_m, config.max_neighbors),
            reason: "must be positive",
        });
    }
    Ok(())
}

/// [`NormalOrientation::Consistent`]: Prim's minimum spanning tree of the graph joining each
/// point to its `k` nearest neighbours, edge weight `1 − |nᵢ · nⱼ|` (nearly parallel normals
/// first), each point flipped to agree with the tree neighbour it is reached from; then each
/// tree (a connected part) flipped as a whole if its normals face away from `centroid` on
/// average (weighted by the cosine).
fn orient_consistently(
    positions: &[Point3<f32>],
    normals: &mut [Vector3<f32>],
    tree: &KdTree3,
    neighborhoods: &Neighborhoods,
    k: usize,
    centroid: Point3<f32>,
) -> Result<()> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    if k == 0 {
        return Err(Error::InvalidParameter {
            op: "estimate_normals",
            name: "Consistent::neighbors",
            value: "0".into(),
            reason: "must be positive",
        });
    }
    let graph: Vec<Vec<u32>> = positions
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            // A searched list of at least k + 1 starts with the k + 1 nearest points: any
            // nearer point lies within its radius, so in the list.
            let searched = neighborhoods.of(i);
            let others = |n: &[Neighbor]| -> Vec<u32> {
                n.iter().map(|n| n.index).filter(|&j| j as usize != i).collect()
            };
            if searched.len() > k {
                others(&searched[..=k])
            } else {
                others(&tree.nearest_k(p, k + 1))
            }
        })
        .collect();
    // Weights lie in [0, 1]: their bit patterns order like the values.
    let weight =
        |n: &[Vector3<f32>], i: usize, j: usize| (1.0 - n[i].dot(&n[j]).abs()).max(0.0).to_bits();
    let mut reached = vec![false; positions.len()];
    let mut heap = BinaryHeap::new();
    for root in 0..positions.len() {
        if reached[root] {
            continue;
        }
        reached[root] = true;
        let mut part = vec![root];
        heap.extend(
            graph[root]
                .iter()
                .map(|&j| Reverse((weight(normals, root, j as usize), root as u32, j))),
        );
        while let Some(Reverse((_, from, to))) = heap.pop() {
            let (from, to) = (from as usize, to as usize);
            if reached[to] {
                continue;
            }
            reached[to] = true;
            if normals[to].dot(&normals[from]) < 0.0 {
                normals[to] = -normals[to];
            }
            part.push(to);
            for &j in &graph[to] {
                if !reached[j as usize] {
                    heap.push(Reverse((weight(normals, to, j as usize), to as u32, j)));
                }
            }
        }
        let facing: f32 = part
            .iter()
            .map(|&i| {
                let d = centroid - positions[i];
                let len = d.norm();
                if len > 0.0 { normals[i].dot(&d) / len } else { 0.0 }
            })
            .sum();
        if facing < 0.0 {
            for &i in &part {
                normals[i] = -normals[i];
            }
        }
    }
    Ok(())
}

/// The eigenvector of the smallest eigenvalue of the neighbourhood covariance.
fn pca_normal<'a>(points: impl Iterator<Item = &'a Point3<f32>> + Clone) -> Vector3<f32> {
    // Centre on the first point before accumulating: world coordinates can be large and the
    // covariance is a difference of big numbers otherwise.
    let mut it = points.clone();
    let Some(origin) = it.next().map(|p| p.cast::<f64>()) else {
        return Vector3::z();
    };
    let (mut sum, mut outer, mut count) = (Vector3::<f64>::zeros(), Matrix3::<f64>::zeros(), 0.0);
    for p in points {
        let d = p.cast::<f64>() - origin;
        sum += d;
        outer += d * d.transpose();
        count += 1.0;
    }
    let mean = sum / count;
    let cov = outer / count - mean * mean.transpose();
    let eig = SymmetricEigen::new(cov);
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::INFINITY), |best, (k, &v)| if v < best.1 { (k, v) } else { best });
    let n = eig.eigenvectors.column(k).into_owned().cast::<f32>();
    n.try_normalize(1e-12).unwrap_or_else(Vector3::z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane_grid() -> PointCloud {
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let (x, y) = (i as f32 * 0.01, j as f32 * 0.01);
                // The plane z = 0.2 x + 0.1 y.
                pts.push(Point3::new(x, y, 0.2 * x + 0.1 * y));
            }
        }
        PointCloud::new(pts)
    }

    #[test]
    fn plane_normals_are_perpendicular_and_oriented() {
        let c = plane_grid();
        let tree = KdTree3::new(c.positions()).unwrap();
        let cfg = NormalConfig {
            radius_m: 0.03,
            max_neighbors: 30,
            orientation: NormalOrientation::TowardsViewpoint(Point3::new(0.0, 0.0, 10.0)),
        };
        let normals = estimate_normals(&c, &tree, &cfg).unwrap();
        let truth = Vector3::new(-0.2f32, -0.1, 1.0).normalize();
        for n in &normals {
            assert!(n.dot(&truth) > 0.999, "normal {n:?}");
        }
        let below = NormalConfig {
            orientation: NormalOrientation::TowardsViewpoint(Point3::new(0.0, 0.0, -10.0)),
            ..cfg
        };
        let flipped = estimate_normals(&c, &tree, &below).unwrap();
        assert!(flipped.iter().all(|n| n.dot(&truth) < -0.999));
    }

    #[test]
    fn sphere_normals_point_to_the_centroid() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..80 {
                let th = std::f32::consts::PI * (i as f32 + 0.5) / 40.0;
                let ph = 2.0 * std::f32::consts::PI * j as f32 / 80.0;
                pts.push(Point3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
            }
        }
        let c = PointCloud::new(pts);
        let tree = KdTree3::new(c.positions()).unwrap();
        let normals = estimate_normals(&c, &tree, &NormalConfig::for_voxel(0.05)).unwrap();
        for (p, n) in c.positions().iter().zip(&normals) {
            assert!(n.dot(&(-p.coords)) > 0.99);
        }
    }

    /// A floor, a step up (its riser) and a platform, as a sensor above the floor sees them:
    /// the centroid lies below the platform, so towards it the platform's normals point down,
    /// against the floor's; propagated over the surface they all point up (and the riser's
    /// towards the floor side).
    #[test]
    fn consistent_normals_agree_across_a_surface_and_move_with_the_cloud() {
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                pts.push(Point3::new(i as f32 * 0.05, j as f32 * 0.05, 0.0)); // floor
            }
        }
        for i in 0..30 {
            for j in 0..60 {
                let (a, b) = (i as f32 * 0.05, j as f32 * 0.05);
                pts.push(Point3::new(3.0, b, a + 0.025)); // riser
                pts.push(Point3::new(3.025 + a, b, 1.5)); // platform
            }
        }
        let cloud = PointCloud::new(pts);
        let tree = KdTree3::new(cloud.positions()).unwrap();
        let config = NormalConfig {
            radius_m: 0.12,
            max_neighbors: 30,
            orientation: NormalOrientation::Consistent { neighbors: 10 },
        };
        let up_from_the_floor_side = |p: &Point3<f32>| {
            if p.x == 3.0 && p.z > 0.0 && p.z < 1.5 { -Vector3::x() } else { Vector3::z() }
        };
        // Points whose PCA normal is well defined (away from the edges), and how many of
        // them point the way a sensor above the floor sees them.
        let score = |normals: &[Vector3<f32>]| {
            let fitted: Vec<f32> = cloud
                .positions()
                .iter()
                .zip(normals)
                .map(|(p, n)| n.dot(&up_from_the_floor_side(p)))
                .filter(|d| d.abs() > 0.9)
                .collect();
            (fitted.len(), fitted.iter().filter(|d| **d > 0.0).count())
        };
        let normals = estimate_normals(&cloud, &tree, &config).unwrap();
        let (fitted, right) = score(&normals);
        assert!(fitted * 10 >= cloud.len() * 9, "{fitted} of {} fitted", cloud.len());
        assert_eq!(right, fitted, "every well-fitted normal is oriented as the sensor sees it");
        let towards_centroid =
            NormalConfig { orientation: NormalOrientation::TowardsCentroid, ..config };
        let (fitted_c, right_c) =
            score(&estimate_normals(&cloud, &tree, &towards_centroid).unwrap());
        assert!(
            right_c + 1000 < fitted_c,
            "towards the centroid the platform flips: {right_c} of {fitted_c}"
        );

        // A rigid motion of the cloud moves the normals with it.
        let motion =
            nalgebra::Isometry3::new(Vector3::new(3.0, -1.0, 2.0), Vector3::new(0.3, 1.2, -0.7));
        let moved = cloud.transformed(&motion);
        let moved_tree = KdTree3::new(moved.positions()).unwrap();
        let moved_normals = estimate_normals(&moved, &moved_tree, &config).unwrap();
        let r = motion.rotation.cast::<f32>();
        let same =
            normals.iter().zip(&moved_normals).filter(|(a, b)| (r * *a).dot(b) > 0.99).count();
        assert!(same * 100 >= cloud.len() * 99, "{same} of {} follow the motion", cloud.len());
        let bad =
            NormalConfig { orientation: NormalOrientation::Consistent { neighbors: 0 }, ..config };
        assert!(estimate_normals(&cloud, &tree, &bad).is_err());
    }

    #[test]
    fn rejects_bad_config_and_foreign_tree() {
        let c = plane_grid();
        let tree = KdTree3::new(&c.positions()[..10]).unwrap();
        assert!(estimate_normals(&c, &tree, &NormalConfig::for_voxel(0.01)).is_err());
        let tree = KdTree3::new(c.positions()).unwrap();
        let bad = NormalConfig { radius_m: -1.0, ..NormalConfig::for_voxel(0.01) };
        assert!(estimate_normals(&c, &tree, &bad).is_err());
    }
}
