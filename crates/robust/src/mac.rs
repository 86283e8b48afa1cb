//! MAC (Zhang et al., "3D Registration with Maximal Cliques", CVPR 2023): a training-free
//! estimator that, instead of one maximum clique of the compatibility graph (TEASER) or one
//! consensus per seed (SC²-PCR), generates one hypothesis from each of many *maximal*
//! cliques, so that a small true clique is not lost to a larger one made of outliers.
//!
//! Steps, as the paper's:
//! 1. the first-order compatibility graph (`|‖sᵢ − sⱼ‖ − ‖tᵢ − tⱼ‖| < d`), and on it the
//!    second-order graph: an edge of the first weighted by the correspondences compatible
//!    with both ends, kept when that weight is positive;
//! 2. the maximal cliques of the second-order graph (Bron–Kerbosch with Tomita's pivot, at
//!    least three nodes), each weighted by the sum of its edges' weights;
//! 3. node-guided selection: for every correspondence, the heaviest maximal clique that
//!    contains it; the distinct cliques so selected are the candidates;
//! 4. one hypothesis per candidate (a weighted Kabsch fit on the clique, node weights = its
//!    edges' weights), refitted on its inliers among all correspondences and scored by the
//!    truncated residual `Σ 1 − r² / d²` over them; the best score wins.
//!
//! Enumeration is exponential in the worst case (a dense cluster of inliers at full overlap
//! has very many maximal cliques); a budget of work — bit-set words touched by the search —
//! bounds it, and the cliques found until then are used (deterministic: the order is fixed).
//! The search finds the large cliques around the best-connected nodes first.
//! Deterministic: no random choice; the per-clique work is collected in clique order.

use msreg_geometry::MatchedPoints;
use msreg_geometry::ports::{Estimate, RobustEstimator};
use nalgebra::Point3;
use rayon::prelude::*;

use crate::compatibility::{
    Compatibility, Hypothesis, Stages, best_estimate, distinct_estimates, refit, set_bits,
};
use crate::error::{Error, Result};
use crate::kabsch::kabsch_weighted;

/// Fewest correspondences a rigid fit needs, and the smallest clique used.
pub const MIN_CORRESPONDENCES: usize = 3;

/// Parameters of [`Mac`], lengths in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct MacConfig {
    /// Two correspondences are compatible when the distances between their points differ by
    /// less than this.
    pub compatibility_m: f64,
    /// A correspondence is an inlier of a transform within this distance.
    pub inlier_distance_m: f64,
    /// At most this many correspondences enter the graph: the best by second-order degree
    /// (the paper's implementation bounds its graph the same way); all when there are fewer.
    pub max_graph_nodes: usize,
    /// Bit-set words the clique search may touch (pivot choice and set intersections)
    /// before it stops with the cliques found so far: its time bound.
    pub max_search_words: usize,
}

impl MacConfig {
    /// The paper's 3DMatch settings (a 2.5–5 cm grid): compatible within 0.1 m, inliers
    /// within 0.1 m; the graph bounded to 1 000 correspondences and the search to 2 · 10⁷
    /// words (a few hundred milliseconds at most).
    pub fn paper_3dmatch() -> Self {
        Self {
            compatibility_m: 0.1,
            inlier_distance_m: 0.1,
            max_graph_nodes: 1000,
            max_search_words: 20_000_000,
        }
    }

    /// [`MacConfig::paper_3dmatch`] with every length scaled by `base_voxel_m / 0.025`.
    pub fn scaled_to_voxel(base_voxel_m: f64) -> Self {
        let k = base_voxel_m / 0.025;
        let paper = Self::paper_3dmatch();
        Self {
            compatibility_m: paper.compatibility_m * k,
            inlier_distance_m: paper.inlier_distance_m * k,
            ..paper
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("MacConfig::compatibility_m", self.compatibility_m),
            ("MacConfig::inlier_distance_m", self.inlier_distance_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidConfig {
                    name,
                    value: v.to_string(),
                    reason: "must be positive and finite",
                });
            }
        }
        for (name, v) in [
            ("MacConfig::max_graph_nodes", self.max_graph_nodes),
            ("MacConfig::max_search_words", self.max_search_words),
        ] {
            if v < MIN_CORRESPONDENCES {
                return Err(Error::InvalidConfig {
                    name,
                    value: v.to_string(),
                    reason: "must be at least 3",
                });
            }
        }
        Ok(())
    }
}

/// The MAC estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Mac {
    config: MacConfig,
}

/// The second-order graph on the correspondences kept: adjacency bit sets over local
/// indices and the edge weights (common first-order neighbours).
struct SecondOrder {
    /// Local node → index among all correspondences.
    nodes: Vec<usize>,
    words: usize,
    bits: Vec<u64>,
    first: Compatibility,
}

impl SecondOrder {
    fn build(src: &[Point3<f64>], tgt: &[Point3<f64>], config: &MacConfig) -> Self {
        let first = Compatibility::build(src, tgt, config.compatibility_m);
        let n = src.len();
        let mut nodes: Vec<usize> = (0..n).collect();
        if n > config.max_graph_nodes {
            let degree = first.second_order_degrees();
            nodes.sort_by(|&a, &b| degree[b].cmp(&degree[a]).then(a.cmp(&b)));
            nodes.truncate(config.max_graph_nodes);
            nodes.sort_unstable();
        }
        let m = nodes.len();
        let words = m.div_ceil(64);
        let bits: Vec<u64> = (0..m)
            .into_par_iter()
            .flat_map_iter(|a| {
                let mut row = vec![0u64; words];
                for b in 0..m {
                    let (i, j) = (nodes[a], nodes[b]);
                    if a != b && first.has(i, j) && first.common(i, j) > 0 {
                        row[b / 64] |= 1 << (b % 64);
                    }
                }
                row
            })
            .collect();
        Self { nodes, words, bits, first }
    }

    fn row(&self, a: usize) -> &[u64] {
        &self.bits[a * self.words..(a + 1) * self.words]
    }

    /// The weight of the edge between local nodes `a` and `b`.
    fn weight(&self, a: usize, b: usize) -> f64 {
        f64::from(self.first.common(self.nodes[a], self.nodes[b]))
    }

    /// The maximal cliques of at least three nodes (local indices, ascending), in the order
    /// Bron–Kerbosch finds them, until the search has touched `max_words` bit-set words.
    fn maximal_cliques(&self, max_words: usize) -> Vec<Vec<usize>> {
        let mut search = CliqueSearch { graph: self, words: 0, max_words, found: Vec::new() };
        let all = full_set(self.nodes.len(), self.words);
        search.expand(&mut Vec::new(), all, vec![0; self.words]);
        search.found
    }
}

/// A bit set with the first `n` of `words · 64` bits set.
fn full_set(n: usize, words: usize) -> Vec<u64> {
    let mut set = vec![0u64; words];
    for b in 0..n {
        set[b / 64] |= 1 << (b % 64);
    }
    set
}

fn count_and(a: &[u64], b: &[u64]) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x & y).count_ones()).sum()
}

struct CliqueSearch<'a> {
    graph: &'a SecondOrder,
    words: usize,
    max_words: usize,
    found: Vec<Vec<usize>>,
}

impl CliqueSearch<'_> {
    /// Bron–Kerbosch with Tomita's pivot: every maximal clique extending `clique` with nodes
    /// of `candidates`, none of `excluded` (each a bit set over the local nodes).
    fn expand(
        &mut self,
        clique: &mut Vec<usize>,
        mut candidates: Vec<u64>,
        mut excluded: Vec<u64>,
    ) {
        if self.words >= self.max_words {
            return;
        }
        if candidates.iter().all(|&w| w == 0) {
            if excluded.iter().all(|&w| w == 0) && clique.len() >= MIN_CORRESPONDENCES {
                let mut c = clique.clone();
                c.sort_unstable();
                // Weighing it later reads a row pair per edge: counted here, so the budget
                // bounds the selection too.
                self.words += c.len() * c.len() / 2 * self.graph.first.words();
                self.found.push(c);
            }
            return;
        }
        // The pivot with the most candidates among its neighbours leaves the fewest branches.
        let n_words = self.graph.words;
        let pivot = set_bits(&candidates)
            .chain(set_bits(&excluded))
            .max_by_key(|&u| (count_and(self.graph.row(u), &candidates), std::cmp::Reverse(u)))
            .unwrap_or(0);
        let scanned = count_and(&candidates, &candidates) + count_and(&excluded, &excluded);
        self.words += (scanned as usize + 1) * n_words;
        let branches: Vec<usize> = set_bits(&candidates)
            .filter(|&v| self.graph.row(pivot)[v / 64] >> (v % 64) & 1 == 0)
            .collect();
        for v in branches {
            let row = self.graph.row(v);
            let next_candidates: Vec<u64> =
                candidates.iter().zip(row).map(|(c, r)| c & r).collect();
            let next_excluded: Vec<u64> = excluded.iter().zip(row).map(|(x, r)| x & r).collect();
            self.words += 2 * n_words;
            clique.push(v);
            self.expand(clique, next_candidates, next_excluded);
            clique.pop();
            candidates[v / 64] &= !(1 << (v % 64));
            excluded[v / 64] |= 1 << (v % 64);
            if self.words >= self.max_words {
                return;
            }
        }
    }
}

impl Mac {
    /// An estimator with `config`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`MacConfig::validate`].
    pub fn new(config: MacConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &MacConfig {
        &self.config
    }

    /// Node-guided selection: for every node, the heaviest of `cliques` that contains it
    /// (the first found on a tie); the distinct selected cliques, in the order found.
    fn select(graph: &SecondOrder, cliques: &[Vec<usize>]) -> Vec<usize> {
        let weight = |c: &[usize]| -> f64 {
            let mut w = 0.0;
            for (k, &a) in c.iter().enumerate() {
                for &b in &c[k + 1..] {
                    w += graph.weight(a, b);
                }
            }
            w
        };
        let weights: Vec<f64> = cliques.par_iter().map(|c| weight(c)).collect();
        let mut best: Vec<Option<usize>> = vec![None; graph.nodes.len()];
        for (id, c) in cliques.iter().enumerate() {
            for &a in c {
                if best[a].is_none_or(|b| weights[id] > weights[b]) {
                    best[a] = Some(id);
                }
            }
        }
        let mut chosen: Vec<usize> = best.into_iter().flatten().collect();
        chosen.sort_unstable();
        chosen.dedup();
        chosen
    }

    /// The hypothesis of one clique (local indices), or `None` when it cannot be fitted.
    fn hypothesis(
        &self,
        clique: &[usize],
        graph: &SecondOrder,
        src: &[Point3<f64>],
        tgt: &[Point3<f64>],
    ) -> Option<Hypothesis> {
        // A node weighs what its edges inside the clique weigh.
        let weights: Vec<f64> = clique
            .iter()
            .map(|&a| clique.iter().filter(|&&b| b != a).map(|&b| graph.weight(a, b)).sum())
            .collect();
        let fit_src: Vec<Point3<f64>> = clique.iter().map(|&a| src[graph.nodes[a]]).collect();
        let fit_tgt: Vec<Point3<f64>> = clique.iter().map(|&a| tgt[graph.nodes[a]]).collect();
        let t = kabsch_weighted(&fit_src, &fit_tgt, &weights).ok()?;
        let (t, inliers, score) = refit(t, src, tgt, self.config.inlier_distance_m)?;
        let clique = clique.iter().map(|&a| graph.nodes[a] as u32).collect();
        Some(Hypothesis { t, inliers, score, support: clique })
    }

    /// Every candidate clique's hypothesis that could be fitted, best first: highest
    /// truncated score, then most inliers, then the earlier clique (deterministic).
    fn ranked(&self, matches: &MatchedPoints) -> Result<Vec<Hypothesis>> {
        const OP: &str = "Mac::estimate";
        crate::error::check_matches(OP, matches, MIN_CORRESPONDENCES)?;
        let (src, tgt) = (matches.src(), matches.tgt());
        let graph = SecondOrder::build(src, tgt, &self.config);
        let cliques = graph.maximal_cliques(self.config.max_search_words);
        let chosen = Self::select(&graph, &cliques);
        let mut hypotheses: Vec<Hypothesis> = chosen
            .par_iter()
            .map(|&id| self.hypothesis(&cliques[id], &graph, src, tgt))
            .collect::<Vec<_>>()
            .into_iter()
            .flatten()
            .collect();
        hypotheses.sort_by(|a, b| {
            b.score.total_cmp(&a.score).then(b.inliers.len().cmp(&a.inliers.len()))
        });
        tracing::debug!(
            cliques = cliques.len(),
            candidates = chosen.len(),
            found = hypotheses.len(),
            "mac finished"
        );
        Ok(hypotheses)
    }
}

/// The stages of an estimate: the winning clique, then the inliers.
const STAGES: Stages = Stages { support: "clique", inliers: "mac" };

impl RobustEstimator for Mac {
    type Error = Error;

    fn name(&self) -> &str {
        "mac"
    }

    fn estimate(&self, matches: &MatchedPoints) -> Result<Estimate> {
        Ok(best_estimate(self.ranked(matches)?, STAGES))
    }

    /// Every candidate clique's hypothesis, best first, near-duplicates of a better one
    /// dropped.
    fn hypotheses(&self, matches: &MatchedPoints, max: usize) -> Result<Vec<Estimate>> {
        let ranked = self.ranked(matches)?;
        Ok(distinct_estimates(ranked, max, self.config.inlier_distance_m, STAGES))
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
    use nalgebra::{Isometry3, Vector3};

    use super::*;

    /// Two groups that each preserve their own distances: five inliers of the true motion
    /// and, far away, four correspondences consistent with another motion (a false clique
    /// smaller than the true one), plus two outliers compatible with nothing.
    fn two_cliques() -> (MatchedPoints, Isometry3<f64>) {
        let truth = Isometry3::new(Vector3::new(0.5, -1.0, 2.0), Vector3::new(0.2, -0.4, 0.9));
        let other = Isometry3::new(Vector3::new(-3.0, 4.0, 0.0), Vector3::new(1.0, 0.3, -0.2));
        let inliers = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.5, 0.0, 0.0),
            Point3::new(0.0, 1.7, 0.0),
            Point3::new(0.0, 0.0, 1.9),
            Point3::new(1.2, 1.1, 0.4),
        ];
        let decoys = [
            Point3::new(30.0, 0.0, 0.0),
            Point3::new(31.1, 0.2, 0.0),
            Point3::new(30.1, 1.3, 0.1),
            Point3::new(30.2, 0.3, 1.4),
        ];
        let mut src: Vec<Point3<f64>> = inliers.to_vec();
        let mut tgt: Vec<Point3<f64>> = inliers.iter().map(|p| truth * p).collect();
        src.extend(decoys);
        tgt.extend(decoys.iter().map(|p| other * p));
        src.extend([Point3::new(-40.0, 5.0, 5.0), Point3::new(60.0, -9.0, 2.0)]);
        tgt.extend([Point3::new(100.0, 0.0, -7.0), Point3::new(-3.0, 80.0, 1.0)]);
        (MatchedPoints::new(src, tgt).unwrap(), truth)
    }

    #[test]
    fn the_hand_built_graph_has_exactly_the_two_cliques_and_the_larger_wins() {
        let (matches, truth) = two_cliques();
        let config = MacConfig { compatibility_m: 0.05, ..MacConfig::paper_3dmatch() };
        let graph = SecondOrder::build(matches.src(), matches.tgt(), &config);
        // Within a group every pair shares the group's other members; across groups the
        // distances are not preserved, and the two outliers touch nothing.
        assert_eq!(graph.weight(0, 1), 3.0);
        assert_eq!(graph.weight(5, 6), 2.0);
        let cliques = graph.maximal_cliques(config.max_search_words);
        assert_eq!(cliques, vec![vec![0, 1, 2, 3, 4], vec![5, 6, 7, 8]]);
        // Every node's heaviest clique is its own group's: both are candidates.
        assert_eq!(Mac::select(&graph, &cliques), vec![0, 1]);
        let mac = Mac::new(config).unwrap();
        let est = mac.estimate(&matches).unwrap();
        assert!(est.valid);
        assert_eq!(est.inliers, vec![0, 1, 2, 3, 4]);
        assert_eq!(est.stages[0].inliers, vec![0, 1, 2, 3, 4], "the winning clique");
        assert!(rotation_error_deg(&est.t_tgt_from_src, &truth) < 1e-9);
        assert!(translation_error_m(&est.t_tgt_from_src, &truth) < 1e-9);
        // The decoy motion is the second hypothesis.
        let all = mac.hypotheses(&matches, 4).unwrap();
        assert_eq!(all.len(), 2);
        assert_eq!(all[1].inliers, vec![5, 6, 7, 8]);
    }

    #[test]
    fn a_work_budget_stops_enumeration_deterministically() {
        let problem = crate::testkit::synthetic_matches(
            &crate::testkit::SyntheticMatchesConfig::cube(200, 0.8, 5),
        )
        .unwrap();
        let config = MacConfig {
            compatibility_m: 0.05,
            inlier_distance_m: 0.05,
            max_search_words: 2_000,
            ..MacConfig::paper_3dmatch()
        };
        let graph = SecondOrder::build(problem.matches.src(), problem.matches.tgt(), &config);
        let few = graph.maximal_cliques(2_000);
        assert_eq!(few, graph.maximal_cliques(2_000));
        assert!(few.len() < graph.maximal_cliques(100_000_000).len());
        let mac = Mac::new(config).unwrap();
        assert_eq!(
            mac.estimate(&problem.matches).unwrap(),
            mac.estimate(&problem.matches).unwrap()
        );
    }

    #[test]
    fn a_bounded_graph_keeps_the_best_connected_correspondences() {
        let (matches, _) = two_cliques();
        let config =
            MacConfig { compatibility_m: 0.05, max_graph_nodes: 5, ..MacConfig::paper_3dmatch() };
        let graph = SecondOrder::build(matches.src(), matches.tgt(), &config);
        assert_eq!(graph.nodes, vec![0, 1, 2, 3, 4], "the true group has the highest degrees");
    }

    #[test]
    fn bad_configs_are_errors() {
        for bad in [
            MacConfig { compatibility_m: 0.0, ..MacConfig::paper_3dmatch() },
            MacConfig { inlier_distance_m: f64::NAN, ..MacConfig::paper_3dmatch() },
            MacConfig { max_graph_nodes: 2, ..MacConfig::paper_3dmatch() },
            MacConfig { max_search_words: 0, ..MacConfig::paper_3dmatch() },
        ] {
            assert!(Mac::new(bad).is_err());
        }
        let scaled = MacConfig::scaled_to_voxel(0.05);
        assert!((scaled.compatibility_m - 0.2).abs() < 1e-12);
    }
}
