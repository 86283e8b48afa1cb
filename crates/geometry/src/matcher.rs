//! Nearest neighbours in descriptor space, with the mutual test of the paper's protocol.
//!
//! Exact search by blocked brute force: squared distances `‖a‖² + ‖b‖² − 2 a·b` for a block
//! of source rows against all target rows come out of one matrix product (nalgebra's gemm),
//! so 5000 × 5000 33-d descriptors take tens of milliseconds. A KD-tree degrades to near brute
//! force at 32–33 dimensions, and brute force is exact by construction.

use nalgebra::{DMatrix, DMatrixView};
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::correspondence::Correspondence;
use crate::descriptors::Descriptors;
use crate::error::{Error, Result};
use crate::ports::FeatureMatcher;

/// Source rows per block: a 256 × 5000 f32 distance block is 5 MB, cache-friendly enough and
/// enough blocks to keep every core busy.
const BLOCK_ROWS: usize = 256;

/// Parameters of [`MutualMatcher`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MatcherConfig {
    /// Match at most this many random points per cloud (`None`: all points).
    pub max_points: Option<usize>,
    /// Keep only mutual nearest neighbours (`true` in the paper's protocol).
    pub mutual: bool,
    /// Seed of the random subsets.
    pub seed: u64,
}

impl MatcherConfig {
    /// The paper's protocol (../shared/SPEC.md §4.1): 5000 random points per cloud, mutual
    /// test.
    pub fn paper(seed: u64) -> Self {
        Self { max_points: Some(5000), mutual: true, seed }
    }
}

/// Nearest-neighbour matcher in descriptor space (any dimension).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MutualMatcher {
    config: MatcherConfig,
}

impl MutualMatcher {
    /// A matcher with these parameters.
    pub fn new(config: MatcherConfig) -> Self {
        Self { config }
    }
}

impl FeatureMatcher for MutualMatcher {
    type Error = Error;

    fn match_features(&self, src: &Descriptors, tgt: &Descriptors) -> Result<Vec<Correspondence>> {
        let (src_ids, a, tgt_ids, b) = subsets(src, tgt, self.config.max_points, self.config.seed)?;
        let nn = nearest_both_ways(&a, &b)?;
        Ok(nn
            .src_to_tgt
            .iter()
            .enumerate()
            .filter(|&(i, &j)| !self.config.mutual || nn.tgt_to_src[j as usize] == i as u32)
            .map(|(i, &j)| Correspondence { src: src_ids[i], tgt: tgt_ids[j as usize] })
            .collect())
    }
}

/// The seeded random subsets both matchers work on: each side's kept indices and their
/// descriptors.
fn subsets(
    src: &Descriptors,
    tgt: &Descriptors,
    max_points: Option<usize>,
    seed: u64,
) -> Result<(Vec<u32>, Descriptors, Vec<u32>, Descriptors)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let src_ids = random_subset(src.len(), max_points, &mut rng)?;
    let tgt_ids = random_subset(tgt.len(), max_points, &mut rng)?;
    let (a, b) = (src.select(&src_ids)?, tgt.select(&tgt_ids)?);
    Ok((src_ids, a, tgt_ids, b))
}

/// Squared norm of every row.
fn sq_norms(d: &Descriptors) -> Vec<f32> {
    (0..d.len()).map(|i| d.row(i).iter().map(|v| v * v).sum()).collect()
}

/// Both sides have the same dimension and at least one row.
fn check_searchable(op: &'static str, a: &Descriptors, b: &Descriptors) -> Result<()> {
    if a.dim() != b.dim() {
        return Err(Error::LengthMismatch {
            op,
            what: "descriptor dimension",
            got: b.dim(),
            expected: a.dim(),
        });
    }
    if a.is_empty() || b.is_empty() {
        return Err(Error::TooFewPoints { op, needed: 1, got: a.len().min(b.len()) });
    }
    Ok(())
}

/// Sorted random indices `< n`, at most `max` of them, without replacement.
fn random_subset(n: usize, max: Option<usize>, rng: &mut ChaCha8Rng) -> Result<Vec<u32>> {
    if u32::try_from(n).is_err() {
        return Err(Error::InvalidParameter {
            op: "match_features",
            name: "descriptors",
            value: n.to_string(),
            reason: "more than u32::MAX rows",
        });
    }
    let mut ids: Vec<u32> = match max {
        Some(m) if m < n => {
            rand::seq::index::sample(rng, n, m).into_iter().map(|i| i as u32).collect()
        }
        _ => (0..n as u32).collect(),
    };
    ids.sort_unstable();
    Ok(ids)
}

/// A candidate nearest neighbour: (squared distance, index).
type Best = (f32, u32);

/// Nearest neighbours in both directions (indices into `a` and `b`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BothWays {
    /// For every row of `a`, its nearest row of `b`.
    pub src_to_tgt: Vec<u32>,
    /// For every row of `b`, its nearest row of `a`.
    pub tgt_to_src: Vec<u32>,
}

/// Exact nearest neighbours from `a` to `b` and from `b` to `a`; ties go to the lower index.
///
/// # Errors
/// [`Error::LengthMismatch`] if the dimensions differ, [`Error::TooFewPoints`] if either side
/// is empty.
pub fn nearest_both_ways(a: &Descriptors, b: &Descriptors) -> Result<BothWays> {
    check_searchable("nearest_both_ways", a, b)?;
    let (n, dim) = (b.len(), b.dim());
    let (na, nb) = (sq_norms(a), sq_norms(b));
    // Row-major n × dim is column-major dim × n: the transpose comes for free.
    let bt = DMatrixView::from_slice(b.as_slice(), dim, n);

    let blocks: Vec<(Vec<u32>, Vec<Best>)> = (0..a.len())
        .step_by(BLOCK_ROWS)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|start| {
            let rows = BLOCK_ROWS.min(a.len() - start);
            let block = DMatrix::from_row_slice(
                rows,
                dim,
                &a.as_slice()[start * dim..(start + rows) * dim],
            );
            let dots = block * bt; // rows × n, column-major
            let mut row_best = vec![(f32::INFINITY, 0u32); rows];
            let mut col_best = vec![(f32::INFINITY, 0u32); n];
            for (j, col) in dots.column_iter().enumerate() {
                for (r, &dot) in col.iter().enumerate() {
                    let d = na[start + r] + nb[j] - 2.0 * dot;
                    if d < row_best[r].0 {
                        row_best[r] = (d, j as u32);
                    }
                    if d < col_best[j].0 {
                        col_best[j] = (d, (start + r) as u32);
                    }
                }
            }
            (row_best.into_iter().map(|(_, j)| j).collect(), col_best)
        })
        .collect();

    let mut src_to_tgt = Vec::with_capacity(a.len());
    let mut best = vec![(f32::INFINITY, 0u32); n];
    // Blocks come in ascending row order, so a strict `<` keeps the lowest index on ties.
    for (rows, cols) in blocks {
        src_to_tgt.extend(rows);
        for (b, c) in best.iter_mut().zip(cols) {
            if c.0 < b.0 {
                *b = c;
            }
        }
    }
    Ok(BothWays { src_to_tgt, tgt_to_src: best.into_iter().map(|(_, i)| i).collect() })
}

/// Parameters of [`KnnMatcher`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KnnConfig {
    /// Match at most this many random points per cloud (`None`: all points).
    pub max_points: Option<usize>,
    /// Candidates per point, in each direction.
    pub k: usize,
    /// Keep at most this many correspondences, the most confident first.
    pub max_correspondences: usize,
    /// Seed of the random subsets.
    pub seed: u64,
}

/// The `k` nearest descriptors of every point, both ways (source → target and target →
/// source), each with a confidence, for low overlap where the mutual test leaves too few
/// inliers: a candidate at squared distance `dᵢ` among a point's `k` gets `1 − dᵢ / d₍ₖ₊₁₎`,
/// a soft ratio test against the first candidate not taken (Lowe's ratio for `k = 1`).
/// Duplicates are merged (the higher confidence kept); the result is sorted by confidence,
/// then by index, and cut to `max_correspondences`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KnnMatcher {
    config: KnnConfig,
}

impl KnnMatcher {
    /// The parameters.
    pub fn config(&self) -> &KnnConfig {
        &self.config
    }

    /// A matcher with these parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `k == 0` or `max_correspondences == 0`.
    pub fn new(config: KnnConfig) -> Result<Self> {
        if config.k == 0 || config.max_correspondences == 0 {
            return Err(Error::InvalidParameter {
                op: "KnnMatcher::new",
                name: "k / max_correspondences",
                value: format!("{} / {}", config.k, config.max_correspondences),
                reason: "must be at least 1",
            });
        }
        Ok(Self { config })
    }

    /// The correspondences with their confidences, most confident first.
    ///
    /// # Errors
    /// As [`nearest_both_ways`].
    pub fn match_with_confidence(
        &self,
        src: &Descriptors,
        tgt: &Descriptors,
    ) -> Result<Vec<(Correspondence, f32)>> {
        let (src_ids, a, tgt_ids, b) = subsets(src, tgt, self.config.max_points, self.config.seed)?;
        let k = self.config.k;
        let mut best: std::collections::HashMap<(u32, u32), f32> = std::collections::HashMap::new();
        let mut add = |s: u32, t: u32, c: f32| {
            let e = best.entry((s, t)).or_insert(c);
            *e = e.max(c);
        };
        for (i, cands) in k_nearest(&a, &b, k + 1)?.iter().enumerate() {
            for (c, t) in with_confidence(cands, k) {
                add(src_ids[i], tgt_ids[t as usize], c);
            }
        }
        for (j, cands) in k_nearest(&b, &a, k + 1)?.iter().enumerate() {
            for (c, s) in with_confidence(cands, k) {
                add(src_ids[s as usize], tgt_ids[j], c);
            }
        }
        let mut out: Vec<(Correspondence, f32)> =
            best.into_iter().map(|((s, t), c)| (Correspondence { src: s, tgt: t }, c)).collect();
        out.sort_by(|x, y| {
            y.1.total_cmp(&x.1).then(x.0.src.cmp(&y.0.src)).then(x.0.tgt.cmp(&y.0.tgt))
        });
        out.truncate(self.config.max_correspondences);
        Ok(out)
    }
}

impl FeatureMatcher for KnnMatcher {
    type Error = Error;

    fn match_features(&self, src: &Descriptors, tgt: &Descriptors) -> Result<Vec<Correspondence>> {
        Ok(self.match_with_confidence(src, tgt)?.into_iter().map(|(c, _)| c).collect())
    }
}

/// The first `k` of `candidates` (ascending squared distance) with `1 − dᵢ / d_k`, `d_k` the
/// candidate after them (or the last one when there are no more).
fn with_confidence(candidates: &[Best], k: usize) -> impl Iterator<Item = (f32, u32)> + '_ {
    let reference = candidates.get(k).or(candidates.last()).map_or(0.0, |c| c.0);
    candidates.iter().take(k).map(move |&(d, j)| {
        let c = if reference > 0.0 { (1.0 - d.max(0.0) / reference).max(0.0) } else { 0.0 };
        (c, j)
    })
}

/// For every row of `a`, its `k` nearest rows of `b` (fewer when `b` is smaller), ascending
/// by squared distance, ties to the lower index.
///
/// # Errors
/// As [`nearest_both_ways`].
pub fn k_nearest(a: &Descriptors, b: &Descriptors, k: usize) -> Result<Vec<Vec<Best>>> {
    check_searchable("k_nearest", a, b)?;
    let (n, dim) = (b.len(), b.dim());
    let k = k.min(n);
    let (na, nb) = (sq_norms(a), sq_norms(b));
    let bt = DMatrixView::from_slice(b.as_slice(), dim, n);
    let blocks: Vec<Vec<Vec<Best>>> = (0..a.len())
        .step_by(BLOCK_ROWS)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|start| {
            let rows = BLOCK_ROWS.min(a.len() - start);
            let block = DMatrix::from_row_slice(
                rows,
                dim,
                &a.as_slice()[start * dim..(start + rows) * dim],
            );
            let dots = block * bt;
            (0..rows)
                .map(|r| {
                    let mut top: Vec<Best> = Vec::with_capacity(k + 1);
                    for j in 0..n {
                        let d = na[start + r] + nb[j] - 2.0 * dots[(r, j)];
                        if top.len() < k || d < top[top.len() - 1].0 {
                            // Insert after equal distances: the lower index stays first.
                            let at = top.partition_point(|c| c.0 <= d);
                            top.insert(at, (d, j as u32));
                            top.truncate(k);
                        }
                    }
                    top
                })
                .collect()
        })
        .collect();
    Ok(blocks.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use rand::Rng as _;

    use super::*;

    fn random_descriptors(n: usize, dim: usize, seed: u64) -> Descriptors {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Descriptors::new(dim, (0..n * dim).map(|_| rng.random::<f32>()).collect()).unwrap()
    }

    fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
    }

    #[test]
    fn agrees_with_direct_distances() {
        let a = random_descriptors(700, 33, 1);
        let b = random_descriptors(500, 33, 2);
        let nn = nearest_both_ways(&a, &b).unwrap();
        for i in 0..a.len() {
            let best =
                (0..b.len()).map(|j| sq_dist(a.row(i), b.row(j))).fold(f32::INFINITY, f32::min);
            let got = sq_dist(a.row(i), b.row(nn.src_to_tgt[i] as usize));
            assert!(got - best <= 1e-4 * best.max(1.0), "row {i}: {got} vs {best}");
        }
        for j in 0..b.len() {
            let best =
                (0..a.len()).map(|i| sq_dist(a.row(i), b.row(j))).fold(f32::INFINITY, f32::min);
            let got = sq_dist(a.row(nn.tgt_to_src[j] as usize), b.row(j));
            assert!(got - best <= 1e-4 * best.max(1.0), "col {j}: {got} vs {best}");
        }
    }

    #[test]
    fn mutual_matches_recover_a_permutation() {
        // Target = source rows shuffled plus small noise: every mutual match is the true one.
        let a = random_descriptors(1000, 32, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let perm = rand::seq::index::sample(&mut rng, 1000, 1000).into_vec();
        let data: Vec<f32> = perm
            .iter()
            .flat_map(|&p| a.row(p).iter().map(|v| v + 1e-4).collect::<Vec<_>>())
            .collect();
        let b = Descriptors::new(32, data).unwrap();
        let m = MutualMatcher::new(MatcherConfig { max_points: None, mutual: true, seed: 0 });
        let c = m.match_features(&a, &b).unwrap();
        assert_eq!(c.len(), 1000);
        assert!(c.iter().all(|c| perm[c.tgt as usize] == c.src as usize));
    }

    #[test]
    fn subsamples_and_is_seeded() {
        let a = random_descriptors(3000, 8, 5);
        let b = random_descriptors(3000, 8, 6);
        let m =
            MutualMatcher::new(MatcherConfig { max_points: Some(1000), mutual: false, seed: 9 });
        let c1 = m.match_features(&a, &b).unwrap();
        assert_eq!(c1.len(), 1000);
        assert_eq!(c1, m.match_features(&a, &b).unwrap());
        let mutual = MutualMatcher::new(MatcherConfig { mutual: true, ..MatcherConfig::paper(9) });
        assert!(mutual.match_features(&a, &b).unwrap().len() < 3000);
    }

    #[test]
    fn k_nearest_agrees_with_sorting_every_distance() {
        let a = random_descriptors(300, 16, 7);
        let b = random_descriptors(400, 16, 8);
        let knn = k_nearest(&a, &b, 5).unwrap();
        for (i, top) in knn.iter().enumerate() {
            let mut all: Vec<(f32, u32)> =
                (0..b.len()).map(|j| (sq_dist(a.row(i), b.row(j)), j as u32)).collect();
            all.sort_by(|x, y| x.0.total_cmp(&y.0));
            let want: Vec<u32> = all[..5].iter().map(|c| c.1).collect();
            let got: Vec<u32> = top.iter().map(|c| c.1).collect();
            assert_eq!(got, want, "row {i}");
        }
        assert_eq!(k_nearest(&a, &random_descriptors(3, 16, 9), 5).unwrap()[0].len(), 3);
    }

    #[test]
    fn knn_matches_hold_the_true_match_beyond_the_nearest_and_rank_by_confidence() {
        // Each target is its source plus noise, and every source has a decoy nearer than its
        // true target: the mutual test keeps the decoys, the 2 nearest keep both.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let a = random_descriptors(200, 8, 12);
        let mut data = Vec::new();
        for i in 0..200 {
            data.extend(a.row(i).iter().map(|v| v + 0.02 * rng.random::<f32>())); // true, 0..200
        }
        for i in 0..200 {
            data.extend(a.row(i).iter().map(|v| v + 0.001)); // decoy, 200..400
        }
        let b = Descriptors::new(8, data).unwrap();
        let m = KnnMatcher::new(KnnConfig {
            max_points: None,
            k: 2,
            max_correspondences: 10_000,
            seed: 0,
        })
        .unwrap();
        let with = m.match_with_confidence(&a, &b).unwrap();
        let truth = with.iter().filter(|(c, _)| c.tgt == c.src).count();
        assert_eq!(truth, 200, "every true match is a candidate");
        assert!(with.windows(2).all(|w| w[0].1 >= w[1].1), "sorted by confidence");
        assert!(with.iter().all(|(_, c)| (0.0..=1.0).contains(c)));
        let mutual = MutualMatcher::new(MatcherConfig { max_points: None, mutual: true, seed: 0 })
            .match_features(&a, &b)
            .unwrap();
        assert!(mutual.iter().filter(|c| c.tgt == c.src).count() < 20);
        let capped = KnnMatcher::new(KnnConfig { max_correspondences: 50, ..*m.config() })
            .unwrap()
            .match_features(&a, &b)
            .unwrap();
        assert_eq!(capped.len(), 50);
        assert!(KnnMatcher::new(KnnConfig { k: 0, ..*m.config() }).is_err());
    }

    #[test]
    fn rejects_mismatched_or_empty_descriptors() {
        let m = MutualMatcher::new(MatcherConfig::paper(0));
        let a = random_descriptors(10, 8, 1);
        assert!(m.match_features(&a, &random_descriptors(10, 9, 1)).is_err());
        assert!(m.match_features(&a, &Descriptors::new(8, vec![]).unwrap()).is_err());
    }
}
