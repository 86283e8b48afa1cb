//! Exact 3-D nearest-neighbour search: a KD-tree over a cloud's positions (kiddo).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;
use rayon::prelude::*;

use crate::error::{Error, Result};

/// A neighbour found by a query: its index in the indexed points and its squared distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbor {
    /// Index into the points the tree was built from.
    pub index: u32,
    /// Squared Euclidean distance to the query, m².
    pub distance_sq: f32,
}

/// A static KD-tree over 3-D points, built once and queried from many threads.
pub struct KdTree3 {
    tree: ImmutableKdTree<f32, 3>,
    len: usize,
}

impl std::fmt::Debug for KdTree3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTree3").field("len", &self.len).finish_non_exhaustive()
    }
}

impl KdTree3 {
    /// Indexes `points` (their order defines [`Neighbor::index`]).
    ///
    /// # Errors
    /// [`Error::TooFewPoints`] for an empty input, [`Error::InvalidParameter`] for a
    /// non-finite coordinate or more than `u32::MAX` points.
    pub fn new(points: &[Point3<f32>]) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::TooFewPoints { op: "KdTree3::new", needed: 1, got: 0 });
        }
        if u32::try_from(points.len()).is_err() {
            return Err(Error::InvalidParameter {
                op: "KdTree3::new",
                name: "points",
                value: points.len().to_string(),
                reason: "more than u32::MAX points",
            });
        }
        if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(Error::InvalidParameter {
                op: "KdTree3::new",
                name: "points",
                value: "non-finite coordinate".into(),
                reason: "every coordinate must be finite",
            });
        }
        let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree =
            ImmutableKdTree::new_from_slice(&coords).map_err(|_| Error::InvalidParameter {
                op: "KdTree3::new",
                name: "points",
                value: points.len().to_string(),
                reason: "the KD-tree could not be built from these points",
            })?;
        Ok(Self { tree, len: points.len() })
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: an empty tree cannot be built.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest indexed point to `q`.
    pub fn nearest(&self, q: &Point3<f32>) -> Neighbor {
        let r = self.tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f32>>().execute();
        Neighbor { index: r.item, distance_sq: r.distance }
    }

    /// The `k` nearest indexed points to `q`, closest first (fewer if the tree is smaller).
    pub fn nearest_k(&self, q: &Point3<f32>, k: usize) -> Vec<Neighbor> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .execute()
            .into_iter()
            .map(|r| Neighbor { index: r.item, distance_sq: r.distance })
            .collect()
    }

    /// At most `k` nearest points within `radius_m` of `q`, closest first (the hybrid search
    /// Open3D uses for normals and FPFH).
    pub fn nearest_k_within(&self, q: &Point3<f32>, k: usize, radius_m: f32) -> Vec<Neighbor> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .within(radius_m * radius_m)
            .execute()
            .into_iter()
            .map(|r| Neighbor { index: r.item, distance_sq: r.distance })
            .collect()
    }

    /// Every point within `radius_m` of `q` (inclusive), in no particular order.
    pub fn within_unsorted(&self, q: &Point3<f32>, radius_m: f32) -> Vec<Neighbor> {
        self.tree
            .query(&[q.x, q.y, q.z])
            .within::<SquaredEuclidean<f32>>(radius_m * radius_m)
            .unsorted()
            .execute()
            .into_iter()
            .map(|r| Neighbor { index: r.item, distance_sq: r.distance })
            .collect()
    }
}

/// Every point's neighbours within `radius_m`, at most `max_neighbors`, nearest first: one
/// search shared by the consumers of smaller neighbourhoods of the same cloud (normals, their
/// orientation graph, FPFH), each of which reads a prefix ([`Neighborhoods::within`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Neighborhoods {
    lists: Vec<Vec<Neighbor>>,
    max_neighbors: usize,
    radius_m: f32,
}

impl Neighborhoods {
    /// The neighbourhoods of `points` in `tree` (usually built on the same points).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a zero count or a radius that is not positive.
    pub fn search(
        tree: &KdTree3,
        points: &[Point3<f32>],
        max_neighbors: usize,
        radius_m: f32,
    ) -> Result<Self> {
        if max_neighbors == 0 || !(radius_m.is_finite() && radius_m > 0.0) {
            return Err(Error::InvalidParameter {
                op: "Neighborhoods::search",
                name: "max_neighbors / radius_m",
                value: format!("{max_neighbors} / {radius_m}"),
                reason: "must be positive",
            });
        }
        let lists =
            points.par_iter().map(|p| tree.nearest_k_within(p, max_neighbors, radius_m)).collect();
        Ok(Self { lists, max_neighbors, radius_m })
    }

    /// Points searched.
    pub fn len(&self) -> usize {
        self.lists.len()
    }

    /// Whether no point was searched.
    pub fn is_empty(&self) -> bool {
        self.lists.is_empty()
    }

    /// Whether [`Neighborhoods::within`] answers `max_neighbors` within `radius_m` exactly.
    pub fn covers(&self, max_neighbors: usize, radius_m: f32) -> bool {
        max_neighbors <= self.max_neighbors && radius_m <= self.radius_m
    }

    /// Point `i`'s neighbours within `radius_m`, at most `max_neighbors`, nearest first: the
    /// answer of [`KdTree3::nearest_k_within`] with those bounds when this search
    /// [`covers`](Neighborhoods::covers) them (up to the order of equidistant points), and a
    /// prefix of the searched list otherwise. Panics if `i` is out of range.
    pub fn within(&self, i: usize, max_neighbors: usize, radius_m: f32) -> &[Neighbor] {
        let list = &self.lists[i];
        let r2 = radius_m * radius_m;
        let n = list.iter().take(max_neighbors).take_while(|n| n.distance_sq <= r2).count();
        &list[..n]
    }

    /// Point `i`'s searched neighbours, nearest first. Panics if `i` is out of range.
    pub fn of(&self, i: usize) -> &[Neighbor] {
        &self.lists[i]
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn random_points(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| Point3::new(rng.random::<f32>(), rng.random::<f32>(), rng.random::<f32>()))
            .collect()
    }

    fn brute_force(points: &[Point3<f32>], q: &Point3<f32>) -> Vec<(u32, f32)> {
        let mut d: Vec<(u32, f32)> =
            points.iter().enumerate().map(|(i, p)| (i as u32, (p - q).norm_squared())).collect();
        d.sort_by(|a, b| a.1.total_cmp(&b.1));
        d
    }

    #[test]
    fn matches_brute_force_oracle() {
        let points = random_points(2000, 7);
        let tree = KdTree3::new(&points).unwrap();
        for q in random_points(200, 8) {
            let oracle = brute_force(&points, &q);
            assert_eq!(tree.nearest(&q).index, oracle[0].0);
            let k: Vec<u32> = tree.nearest_k(&q, 10).iter().map(|n| n.index).collect();
            let expect: Vec<u32> = oracle[..10].iter().map(|o| o.0).collect();
            assert_eq!(k, expect);
            let r = 0.1f32;
            let mut within: Vec<u32> =
                tree.within_unsorted(&q, r).iter().map(|n| n.index).collect();
            within.sort_unstable();
            let mut expect: Vec<u32> =
                oracle.iter().filter(|o| o.1 <= r * r).map(|o| o.0).collect();
            expect.sort_unstable();
            assert_eq!(within, expect);
            let hybrid = tree.nearest_k_within(&q, 5, r);
            assert!(hybrid.len() <= 5 && hybrid.iter().all(|n| n.distance_sq <= r * r));
            assert_eq!(hybrid.len(), expect.len().min(5));
        }
    }

    #[test]
    fn a_shared_search_answers_every_smaller_neighbourhood() {
        let points = random_points(3000, 9);
        let tree = KdTree3::new(&points).unwrap();
        let shared = Neighborhoods::search(&tree, &points, 40, 0.15).unwrap();
        assert_eq!(shared.len(), points.len());
        for (k, r) in [(40, 0.15), (10, 0.15), (40, 0.05), (5, 0.08)] {
            assert!(shared.covers(k, r));
            for (i, p) in points.iter().enumerate().step_by(13) {
                assert_eq!(shared.within(i, k, r), tree.nearest_k_within(p, k, r).as_slice());
            }
        }
        assert!(!shared.covers(41, 0.15) && !shared.covers(40, 0.16));
        // Dense enough that some lists stop at the count, sparse enough that some stop at
        // the radius.
        assert!((0..points.len()).any(|i| shared.of(i).len() == 40));
        assert!((0..points.len()).any(|i| shared.of(i).len() < 40));
        assert!(Neighborhoods::search(&tree, &points, 0, 0.1).is_err());
        assert!(Neighborhoods::search(&tree, &points, 5, 0.0).is_err());
        assert!(Neighborhoods::search(&tree, &points, 5, f32::NAN).is_err());
    }

    #[test]
    fn rejects_empty_and_non_finite() {
        assert!(KdTree3::new(&[]).is_err());
        assert!(KdTree3::new(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_err());
    }
}
