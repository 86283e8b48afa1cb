//! The pairwise-consistency graph (SPEC §5 steps 2–3): one vertex per correspondence, an
//! edge `(i, j)` iff the lengths of the two sides' TIMs agree up to the noise:
//! `| ‖dst_j − dst_i‖ − s·‖src_j − src_i‖ | ≤ 2·β₀·√cbar2`.
//!
//! ## Storage
//! A dense bit matrix: row `i` holds `⌈N/64⌉` words whose set bits are the neighbours of `i`.
//! That is `N²/8` bytes (3.1 MB at N = 5000) whatever the density, against the
//! `N(N−1)/2 × 6` doubles TEASER++ keeps (1.8 GB at N = 5000); no pairwise measurement is
//! stored. The clique search works on these rows with word-wide AND and popcount.
//!
//! Rows are built in parallel, each by one task from both sides' points, so the matrix is
//! symmetric by construction: `‖a − b‖` and `‖b − a‖` round identically.

use nalgebra::Point3;
use rayon::prelude::*;

/// The consistency graph as a symmetric bit matrix without self-loops.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConsistencyGraph {
    vertices: usize,
    words: usize,
    bits: Vec<u64>,
}

impl ConsistencyGraph {
    /// Builds the graph of `src[k] ↔ dst[k]` for scale `scale` and edge tolerance
    /// `tolerance_m` (`2·β₀·√cbar2`). `src` and `dst` must have the same length.
    pub fn build(src: &[Point3<f64>], dst: &[Point3<f64>], scale: f64, tolerance_m: f64) -> Self {
        let n = src.len().min(dst.len());
        let words = n.div_ceil(64);
        let mut bits = vec![0u64; n * words];
        if words == 0 {
            return Self { vertices: n, words, bits };
        }
        // Structure of arrays so that the inner loop over 64 candidates vectorises.
        let column = |points: &[Point3<f64>], axis: usize| -> Vec<f64> {
            points[..n].iter().map(|p| p[axis]).collect()
        };
        let (sx, sy, sz) = (column(src, 0), column(src, 1), column(src, 2));
        let (dx, dy, dz) = (column(dst, 0), column(dst, 1), column(dst, 2));
        bits.par_chunks_mut(words).enumerate().for_each(|(i, row)| {
            let (six, siy, siz) = (sx[i], sy[i], sz[i]);
            let (dix, diy, diz) = (dx[i], dy[i], dz[i]);
            for (w, word) in row.iter_mut().enumerate() {
                let start = w * 64;
                let end = (start + 64).min(n);
                let mut mask = 0u64;
                for j in start..end {
                    let (a, b, c) = (sx[j] - six, sy[j] - siy, sz[j] - siz);
                    let (e, f, g) = (dx[j] - dix, dy[j] - diy, dz[j] - diz);
                    let src_len = (a * a + b * b + c * c).sqrt();
                    let dst_len = (e * e + f * f + g * g).sqrt();
                    let consistent = (dst_len - scale * src_len).abs() <= tolerance_m;
                    mask |= u64::from(consistent) << (j - start);
                }
                *word = mask;
            }
            // No self-loops: every vertex is trivially consistent with itself.
            row[i / 64] &= !(1u64 << (i % 64));
        });
        Self { vertices: n, words, bits }
    }

    /// A graph from an explicit edge list (tests, other front ends). Edges with an endpoint
    /// `≥ vertices` and self-loops are ignored.
    pub fn from_edges(vertices: usize, edges: &[(u32, u32)]) -> Self {
        let words = vertices.div_ceil(64);
        let mut bits = vec![0u64; vertices * words];
        for &(a, b) in edges {
            let (a, b) = (a as usize, b as usize);
            if a != b && a < vertices && b < vertices {
                bits[a * words + b / 64] |= 1 << (b % 64);
                bits[b * words + a / 64] |= 1 << (a % 64);
            }
        }
        Self { vertices, words, bits }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.vertices
    }

    /// Whether the graph has no vertex.
    pub fn is_empty(&self) -> bool {
        self.vertices == 0
    }

    /// Words per row, `⌈len / 64⌉`.
    pub fn words(&self) -> usize {
        self.words
    }

    /// The neighbours of `v` as a bit row of [`ConsistencyGraph::words`] words. `v < len`.
    pub fn row(&self, v: usize) -> &[u64] {
        &self.bits[v * self.words..(v + 1) * self.words]
    }

    /// Whether `a` and `b` are adjacent. Both `< len`.
    pub fn has_edge(&self, a: usize, b: usize) -> bool {
        self.row(a)[b / 64] >> (b % 64) & 1 == 1
    }

    /// The degree of `v < len`.
    pub fn degree(&self, v: usize) -> usize {
        popcount(self.row(v))
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum::<usize>() / 2
    }

    /// Edges over vertex pairs, in `[0, 1]` (0 for fewer than two vertices).
    pub fn density(&self) -> f64 {
        let n = self.vertices as f64;
        if self.vertices < 2 { 0.0 } else { self.edge_count() as f64 / (n * (n - 1.0) / 2.0) }
    }

    /// Whether `clique` (any order) is a clique of the graph.
    pub fn is_clique(&self, clique: &[u32]) -> bool {
        clique.iter().enumerate().all(|(i, &a)| {
            clique[i + 1..].iter().all(|&b| a != b && self.has_edge(a as usize, b as usize))
        })
    }
}

/// Set bits of a bit row.
pub(crate) fn popcount(row: &[u64]) -> usize {
    row.iter().map(|w| w.count_ones() as usize).sum()
}

/// Calls `f(index)` for every set bit of `row`, ascending.
pub(crate) fn for_each_bit(row: &[u64], mut f: impl FnMut(usize)) {
    for (w, &word) in row.iter().enumerate() {
        let mut word = word;
        while word != 0 {
            let b = word.trailing_zeros() as usize;
            f(w * 64 + b);
            word &= word - 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn matches_the_pairwise_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 150;
        let random = |rng: &mut ChaCha8Rng| {
            Point3::new(rng.random::<f64>(), rng.random::<f64>(), rng.random::<f64>())
        };
        let src: Vec<_> = (0..n).map(|_| random(&mut rng)).collect();
        let dst: Vec<_> = (0..n).map(|_| random(&mut rng)).collect();
        for scale in [1.0, 1.7] {
            let graph = ConsistencyGraph::build(&src, &dst, scale, 0.1);
            assert_eq!(graph.len(), n);
            let mut edges = 0;
            for i in 0..n {
                assert!(!graph.has_edge(i, i));
                for j in 0..n {
                    if i == j {
                        continue;
                    }
                    let expected =
                        ((dst[j] - dst[i]).norm() - scale * (src[j] - src[i]).norm()).abs() <= 0.1;
                    assert_eq!(graph.has_edge(i, j), expected, "({i}, {j})");
                    edges += usize::from(expected && i < j);
                }
            }
            assert_eq!(graph.edge_count(), edges);
            assert!(graph.density() > 0.0 && graph.density() < 1.0);
        }
    }

    #[test]
    fn edge_list_graph_and_clique_check() {
        let graph = ConsistencyGraph::from_edges(70, &[(0, 1), (1, 2), (0, 2), (2, 69), (5, 5)]);
        assert_eq!(graph.edge_count(), 4);
        assert_eq!(graph.degree(2), 3);
        assert!(graph.is_clique(&[0, 1, 2]));
        assert!(!graph.is_clique(&[0, 1, 69]));
        let mut seen = Vec::new();
        for_each_bit(graph.row(2), |b| seen.push(b));
        assert_eq!(seen, [0, 1, 69]);
        assert!(ConsistencyGraph::build(&[], &[], 1.0, 0.1).is_empty());
    }
}
