//! Maximum clique of the consistency graph (SPEC §5 step 3), exact or heuristic.
//!
//! ## Algorithm
//! 1. **Cores.** Core numbers and a degeneracy ordering by bucket peeling
//!    (Batagelj–Zaversnik). `max core + 1` bounds the clique size from above.
//! 2. **Greedy lower bound.** Every vertex gets the upper bound `min(core + 1, colours of a
//!    greedy colouring of its neighbourhood + 1)`. From the vertices in decreasing bound
//!    order (the first [`HEURISTIC_GREEDY_STARTS`] in [`MaxCliqueMode::Heuristic`], the first
//!    [`EXACT_GREEDY_STARTS`] in [`MaxCliqueMode::Exact`]), skipping those whose bound cannot reach the best so far,
//!    grow a clique by repeatedly adding the candidate with the most neighbours among the
//!    remaining candidates. Starts run in batches of 64; members of the best clique of the
//!    earlier batches are not grown from again. Choosing by degree *inside
//!    the candidate set* (rather than by global degree or core, as PMC does) is what finds
//!    the inlier clique at 99 % outliers, where inliers and outliers have the same degrees.
//!    In [`MaxCliqueMode::Heuristic`] this is the answer; if it meets the core bound it is
//!    the answer in both modes.
//! 3. **Branch and bound** ([`MaxCliqueMode::Exact`]). Vertex `v_i` of the degeneracy
//!    ordering owns the cliques whose earliest member it is: its subproblem is its later
//!    neighbours, pruned by core number and by degree inside the subproblem (neighbourhood
//!    cores), copied into a local bit matrix and searched depth first with greedy-colouring
//!    bounds (Tomita's MCQ/San Segundo's BBMC: colour classes built with word-wide AND-NOT,
//!    branching from the highest colour). Subproblems run in parallel (rayon) and prune
//!    against one shared atomic best.
//!
//! ## Determinism
//! The shared best packs `(size, owner)` into one `u64` (a larger size wins, then the
//! earlier owner), so a subproblem prunes only branches that cannot beat *or tie with an
//! earlier owner*. A subproblem's local graph depends only on the input and the greedy
//! bound (never on the live best), and pruning never removes a branch that holds the
//! subproblem's first clique of the final size; hence the result — the first maximum clique,
//! in depth-first order, of the earliest owner that has one — is the same on any number of
//! threads and any schedule. The one exception is a search stopped by the time limit: it
//! returns the best clique found so far, which depends on timing.
//!
//! ## Time limit
//! Checked every [`NODES_PER_CLOCK_CHECK`] search nodes inside every subproblem, plus a
//! shared stop flag read at every node, so the search overruns the limit by at most one
//! node's colouring per thread (TEASER++ checks only between top-level steps).

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use super::config::MaxCliqueMode;
use super::graph::{ConsistencyGraph, for_each_bit, popcount};

/// Search nodes between two readings of the clock in the exact search.
pub const NODES_PER_CLOCK_CHECK: u64 = 256;

/// Recursion depth (core bound) above which the exact search runs on threads with a stack
/// sized for it.
const DEEP_SEARCH: usize = 512;
const STACK_BASE_BYTES: usize = 1 << 20;
/// Generous: one `expand` frame is a few hundred bytes.
const STACK_PER_LEVEL_BYTES: usize = 2048;

/// What the clique search found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaxClique {
    /// The clique, vertex indices ascending (empty only for an empty graph).
    pub clique: Vec<u32>,
    /// Whether the clique is proven maximum (exact search completed, or the greedy clique
    /// met the core bound).
    pub proven_maximum: bool,
    /// Whether the exact search was stopped by the time limit.
    pub timed_out: bool,
    /// Size of the greedy clique (the lower bound).
    pub greedy_size: usize,
    /// `max core + 1`, the upper bound from the core decomposition.
    pub core_bound: usize,
}

/// Core numbers and the degeneracy ordering of a graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreDecomposition {
    /// `cores[v]`: the largest `k` such that `v` belongs to the `k`-core.
    pub cores: Vec<u32>,
    /// Vertices in peeling order: each has at most `max core` neighbours after it.
    pub order: Vec<u32>,
}

/// Core numbers by bucket peeling in `O(N²/64 + E)` on the bit matrix. Ties are broken by
/// vertex index, so the ordering is deterministic.
pub fn core_decomposition(graph: &ConsistencyGraph) -> CoreDecomposition {
    let n = graph.len();
    let mut degree: Vec<usize> = (0..n).map(|v| graph.degree(v)).collect();
    let max_degree = degree.iter().copied().max().unwrap_or(0);
    // bin[d]: first position of degree d in `vert` (counting sort, stable by index).
    let mut bin = vec![0usize; max_degree + 2];
    for &d in &degree {
        bin[d + 1] += 1;
    }
    for d in 1..bin.len() {
        bin[d] += bin[d - 1];
    }
    let mut next = bin.clone();
    let mut vert = vec![0usize; n];
    let mut pos = vec![0usize; n];
    for v in 0..n {
        let d = degree[v];
        pos[v] = next[d];
        vert[next[d]] = v;
        next[d] += 1;
    }
    for i in 0..n {
        let v = vert[i];
        let dv = degree[v];
        for_each_bit(graph.row(v), |u| {
            let du = degree[u];
            if du > dv {
                // Move u to the front of its bin, then shrink the bin past it.
                let pu = pos[u];
                let pw = bin[du];
                let w = vert[pw];
                if u != w {
                    vert.swap(pu, pw);
                    pos[u] = pw;
                    pos[w] = pu;
                }
                bin[du] += 1;
                degree[u] -= 1;
            }
        });
    }
    CoreDecomposition {
        cores: degree.iter().map(|&d| d as u32).collect(),
        order: vert.iter().map(|&v| v as u32).collect(),
    }
}

/// A maximum clique of `graph` (or the greedy one in [`MaxCliqueMode::Heuristic`]); the
/// exact search stops after `time_limit` (measured from this call) with the best clique
/// found so far. The graph must have at most `u32::MAX` vertices.
pub fn max_clique(
    graph: &ConsistencyGraph,
    mode: MaxCliqueMode,
    time_limit: Option<Duration>,
) -> MaxClique {
    let started = Instant::now();
    let n = graph.len();
    if n == 0 {
        return MaxClique {
            clique: Vec::new(),
            proven_maximum: true,
            timed_out: false,
            greedy_size: 0,
            core_bound: 0,
        };
    }
    let cores = core_decomposition(graph);
    let core_bound = cores.cores.iter().copied().max().map_or(0, |c| c as usize + 1);
    let starts = match mode {
        MaxCliqueMode::Exact => EXACT_GREEDY_STARTS,
        MaxCliqueMode::Heuristic => HEURISTIC_GREEDY_STARTS,
    };
    let greedy = greedy_clique(graph, &cores.cores, starts);
    let greedy_size = greedy.len();
    if mode == MaxCliqueMode::Heuristic || greedy_size >= core_bound {
        return MaxClique {
            proven_maximum: greedy_size >= core_bound,
            clique: greedy,
            timed_out: false,
            greedy_size,
            core_bound,
        };
    }
    let deadline = time_limit.and_then(|limit| started.checked_add(limit));
    let search = Search::new(graph, &cores, greedy_size, deadline);
    search.run();
    let timed_out = search.stop.load(Ordering::Relaxed);
    let found = search.clique.into_inner().unwrap_or_else(PoisonError::into_inner);
    let clique = match found {
        Some((_, clique)) if clique.len() >= greedy_size => clique,
        _ => greedy,
    };
    MaxClique { clique, proven_maximum: !timed_out, timed_out, greedy_size, core_bound }
}

/// Starts of the greedy pass in [`MaxCliqueMode::Exact`]: the branch and bound proves (or
/// improves) the bound anyway, so a few promising starts suffice.
pub const EXACT_GREEDY_STARTS: usize = 64;

/// Starts of the greedy pass in [`MaxCliqueMode::Heuristic`]: four batches. PMC grows from
/// every vertex; ordering the starts by their colour bound puts the promising ones first, and
/// growing from all of them made the heuristic slower than the exact search on large cliques
/// (every non-member of a 500-clique whose bound reaches 500 was grown again).
pub const HEURISTIC_GREEDY_STARTS: usize = 4 * GREEDY_BATCH;

/// Starts grown in parallel before the best clique is updated; a start that is a member of
/// the best clique of the earlier batches is skipped. The batches make that skip (and so
/// the result) independent of the thread count.
pub const GREEDY_BATCH: usize = 64;

/// The greedy clique: the largest grown from the starts, the earliest start among equals;
/// sorted ascending. Starts are ordered by their upper bound `min(core + 1, colours of the
/// neighbourhood + 1)`, descending, then by index: the neighbourhood colouring is what
/// tells an inlier from an outlier when their degrees agree. `max_starts` keeps only the
/// first ones.
fn greedy_clique(graph: &ConsistencyGraph, cores: &[u32], max_starts: usize) -> Vec<u32> {
    let words = graph.words();
    let bounds: Vec<usize> = (0..graph.len())
        .into_par_iter()
        .map_init(
            || (vec![0u64; words], vec![0u64; words]),
            |(mask, class), v| {
                mask.copy_from_slice(graph.row(v));
                (colour_count(graph, mask, class) + 1).min(cores[v] as usize + 1)
            },
        )
        .collect();
    let mut starts: Vec<u32> = (0..graph.len() as u32).collect();
    starts.sort_by_key(|&v| (std::cmp::Reverse(bounds[v as usize]), v));
    starts.truncate(max_starts.max(1));
    let mut result: Vec<u32> = Vec::new();
    let mut in_result = vec![false; graph.len()];
    for batch in starts.chunks(GREEDY_BATCH) {
        // A later batch matters only with a strictly larger clique (ties go to the earlier
        // start); within a batch, ties are kept: they decide which clique wins, so cutting
        // them would depend on timing.
        let best = AtomicUsize::new(if result.is_empty() { 0 } else { result.len() + 1 });
        let grown: Vec<Option<Vec<u32>>> = batch
            .par_iter()
            .map_init(
                || GrowScratch::new(graph),
                |scratch, &v| {
                    // Members of the best clique so far would mostly grow it again.
                    if in_result[v as usize] || bounds[v as usize] < best.load(Ordering::Relaxed) {
                        return None;
                    }
                    let clique = grow(graph, v as usize, scratch, &best)?;
                    best.fetch_max(clique.len(), Ordering::Relaxed);
                    Some(clique)
                },
            )
            .collect();
        let mut improved = false;
        for clique in grown.into_iter().flatten() {
            if clique.len() > result.len() {
                result = clique;
                improved = true;
            }
        }
        if improved {
            for &v in &result {
                in_result[v as usize] = true;
            }
        }
    }
    result
}

/// Per-thread buffers of the greedy pass.
struct GrowScratch {
    candidates: Vec<u64>,
    removed: Vec<u64>,
    members: Vec<u32>,
    /// `degree[u]`: neighbours of candidate `u` among the candidates (stale elsewhere).
    degree: Vec<u32>,
}

impl GrowScratch {
    fn new(graph: &ConsistencyGraph) -> Self {
        Self {
            candidates: vec![0; graph.words()],
            removed: vec![0; graph.words()],
            members: Vec::new(),
            degree: vec![0; graph.len()],
        }
    }

    fn recount(&mut self, graph: &ConsistencyGraph, lo: usize, hi: usize) {
        for &u in &self.members {
            let row = graph.row(u as usize);
            self.degree[u as usize] =
                (lo..hi).map(|w| (row[w] & self.candidates[w]).count_ones()).sum();
        }
    }
}

/// Grows a clique from `v` by most-connected candidate (ties to the lowest index); `None`
/// once it can no longer reach `best`. Degrees inside the candidate set are kept up to date
/// incrementally (subtracting the neighbours of the removed candidates, or recounting when
/// fewer candidates remain than were removed), so a step costs what it removes.
fn grow(
    graph: &ConsistencyGraph,
    v: usize,
    s: &mut GrowScratch,
    best: &AtomicUsize,
) -> Option<Vec<u32>> {
    s.candidates.copy_from_slice(graph.row(v));
    s.members.clear();
    for_each_bit(&s.candidates, |u| s.members.push(u as u32));
    let (mut lo, mut hi) = nonzero_span(&s.candidates);
    s.recount(graph, lo, hi);
    let mut clique = vec![v as u32];
    while !s.members.is_empty() {
        if clique.len() + s.members.len() < best.load(Ordering::Relaxed) {
            return None;
        }
        let mut u = s.members[0];
        for &w in &s.members[1..] {
            if s.degree[w as usize] > s.degree[u as usize] {
                u = w;
            }
        }
        clique.push(u);
        // Keep u's neighbours; u itself (no self-loop) lands among the removed.
        let row_u = graph.row(u as usize);
        let mut removed = 0;
        for ((c, r), &keep) in
            s.candidates[lo..hi].iter_mut().zip(&mut s.removed[lo..hi]).zip(&row_u[lo..hi])
        {
            *r = *c & !keep;
            *c &= keep;
            removed += r.count_ones() as usize;
        }
        let candidates = &s.candidates;
        s.members.retain(|&w| candidates[w as usize / 64] >> (w % 64) & 1 == 1);
        if s.members.is_empty() {
            break;
        }
        let old = (lo, hi);
        (lo, hi) = nonzero_span(&s.candidates[old.0..old.1]);
        (lo, hi) = (lo + old.0, hi + old.0);
        if s.members.len() <= removed {
            s.recount(graph, lo, hi);
        } else {
            for w in old.0..old.1 {
                let mut word = s.removed[w];
                while word != 0 {
                    let x = w * 64 + word.trailing_zeros() as usize;
                    word &= word - 1;
                    let row_x = graph.row(x);
                    for (k, (&r, &c)) in row_x[lo..hi].iter().zip(&s.candidates[lo..hi]).enumerate()
                    {
                        let mut both = r & c;
                        while both != 0 {
                            let y = (lo + k) * 64 + both.trailing_zeros() as usize;
                            s.degree[y] -= 1;
                            both &= both - 1;
                        }
                    }
                }
            }
        }
    }
    clique.sort_unstable();
    Some(clique)
}

/// `[first, last + 1)` word range holding every set bit (`(0, 0)` for none).
fn nonzero_span(row: &[u64]) -> (usize, usize) {
    let lo = row.iter().position(|&w| w != 0).unwrap_or(0);
    let hi = row.iter().rposition(|&w| w != 0).map_or(lo, |p| p + 1);
    (lo, hi)
}

/// `(size, owner)` packed so that a larger `u64` is a better result: larger size, then
/// earlier owner.
fn pack(size: usize, owner: u32) -> u64 {
    ((size as u64) << 32) | u64::from(u32::MAX - owner)
}

/// The shared state of the exact search.
struct Search<'a> {
    graph: &'a ConsistencyGraph,
    cores: &'a [u32],
    order: &'a [u32],
    position: Vec<u32>,
    /// The greedy size: the deterministic threshold that shapes every subproblem.
    lower_bound: usize,
    best: AtomicU64,
    clique: Mutex<Option<(u64, Vec<u32>)>>,
    stop: AtomicBool,
    deadline: Option<Instant>,
}

/// One subproblem: the owner's later neighbours as a local bit matrix.
struct Local {
    /// Global vertex of each local vertex.
    global: Vec<u32>,
    words: usize,
    rows: Vec<u64>,
}

impl Local {
    fn row(&self, v: usize) -> &[u64] {
        &self.rows[v * self.words..(v + 1) * self.words]
    }
}

/// Per-thread buffers, reused across subproblems.
struct Scratch {
    mask: Vec<u64>,
    /// A second global-width row for [`colour_count`].
    class: Vec<u64>,
    local_of: Vec<u32>,
    candidates: Vec<u32>,
    inside: Vec<u32>,
    words: Vec<Vec<u64>>,
    lists: Vec<(Vec<u32>, Vec<u32>)>,
    nodes: u64,
}

impl Scratch {
    fn new(graph: &ConsistencyGraph) -> Self {
        Self {
            mask: vec![0; graph.words()],
            class: vec![0; graph.words()],
            local_of: vec![u32::MAX; graph.len()],
            candidates: Vec::new(),
            inside: Vec::new(),
            words: Vec::new(),
            lists: Vec::new(),
            nodes: 0,
        }
    }

    fn take_words(&mut self, len: usize) -> Vec<u64> {
        let mut v = self.words.pop().unwrap_or_default();
        v.clear();
        v.resize(len, 0);
        v
    }
}

impl<'a> Search<'a> {
    fn new(
        graph: &'a ConsistencyGraph,
        cores: &'a CoreDecomposition,
        lower_bound: usize,
        deadline: Option<Instant>,
    ) -> Self {
        let mut position = vec![0u32; graph.len()];
        for (i, &v) in cores.order.iter().enumerate() {
            position[v as usize] = i as u32;
        }
        Self {
            graph,
            cores: &cores.cores,
            order: &cores.order,
            position,
            lower_bound,
            // Any subproblem's clique of the greedy size beats this: the search re-finds one,
            // so the result does not depend on which start the greedy pass used.
            best: AtomicU64::new(pack(lower_bound, u32::MAX)),
            clique: Mutex::new(None),
            stop: AtomicBool::new(false),
            deadline,
        }
    }

    fn run(&self) {
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.stop.store(true, Ordering::Relaxed);
            return;
        }
        let work = || {
            (0..self.order.len()).into_par_iter().for_each_init(
                || Scratch::new(self.graph),
                |scratch, i| {
                    if !self.stop.load(Ordering::Relaxed) {
                        self.subproblem(i as u32, scratch);
                    }
                },
            );
        };
        // The search recurses once per clique member: give deep searches a pool with the
        // caller's thread count and a stack sized for the core bound.
        let depth = self.cores.iter().copied().max().unwrap_or(0) as usize + 1;
        if depth > DEEP_SEARCH {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(rayon::current_num_threads())
                .stack_size(STACK_BASE_BYTES + depth * STACK_PER_LEVEL_BYTES)
                .build();
            if let Ok(pool) = pool {
                pool.install(work);
                return;
            }
        }
        work();
    }

    fn beaten(&self, bound: usize, owner: u32) -> bool {
        pack(bound, owner) <= self.best.load(Ordering::Relaxed)
    }

    /// Searches the cliques owned by the `owner`-th vertex of the degeneracy ordering.
    fn subproblem(&self, owner: u32, scratch: &mut Scratch) {
        let graph = self.graph;
        let v = self.order[owner as usize] as usize;
        let need = self.lower_bound;
        if (self.cores[v] as usize + 1) < need || self.beaten(self.cores[v] as usize + 1, owner) {
            return;
        }
        // Later neighbours that can be in a clique of `need` members (core ≥ need − 1).
        scratch.candidates.clear();
        for_each_bit(graph.row(v), |u| {
            if self.position[u] > owner && self.cores[u] as usize + 2 > need {
                scratch.candidates.push(u as u32);
            }
        });
        if scratch.candidates.len() + 1 < need || self.beaten(scratch.candidates.len() + 1, owner) {
            return;
        }
        // A greedy colouring on the global rows bounds the subproblem before anything is
        // copied: at high outlier ratios it dismisses almost every outlier's subproblem.
        for &u in &scratch.candidates {
            scratch.mask[u as usize / 64] |= 1 << (u % 64);
        }
        let colours = colour_count(graph, &mut scratch.mask, &mut scratch.class);
        if colours + 1 < need || self.beaten(colours + 1, owner) {
            return;
        }
        // Neighbourhood cores: with v, a member of a `need`-clique has ≥ need − 2 neighbours
        // among the candidates. Peel until stable.
        loop {
            if scratch.candidates.len() + 1 < need
                || self.beaten(scratch.candidates.len() + 1, owner)
            {
                return;
            }
            for &u in &scratch.candidates {
                scratch.mask[u as usize / 64] |= 1 << (u % 64);
            }
            scratch.inside.clear();
            for &u in &scratch.candidates {
                let row = graph.row(u as usize);
                let inside: u32 =
                    row.iter().zip(&scratch.mask).map(|(a, b)| (a & b).count_ones()).sum();
                scratch.inside.push(inside);
            }
            let before = scratch.candidates.len();
            let mut kept = 0;
            for k in 0..before {
                let u = scratch.candidates[k];
                if scratch.inside[k] as usize + 2 >= need {
                    scratch.candidates[kept] = u;
                    scratch.inside[kept] = scratch.inside[k];
                    kept += 1;
                } else {
                    scratch.mask[u as usize / 64] &= !(1 << (u % 64));
                }
            }
            scratch.candidates.truncate(kept);
            scratch.inside.truncate(kept);
            if kept == before {
                break;
            }
            for &u in &scratch.candidates {
                scratch.mask[u as usize / 64] &= !(1 << (u % 64));
            }
        }
        // Local order: most connected first (a good greedy colouring), ties by index.
        let mut local: Vec<(u32, u32)> =
            scratch.candidates.iter().copied().zip(scratch.inside.iter().copied()).collect();
        local.sort_unstable_by_key(|&(u, inside)| (std::cmp::Reverse(inside), u));
        let count = local.len();
        for (j, &(u, _)) in local.iter().enumerate() {
            scratch.local_of[u as usize] = j as u32;
        }
        let words = count.div_ceil(64);
        let mut rows = vec![0u64; count * words];
        for (j, &(u, _)) in local.iter().enumerate() {
            let row = graph.row(u as usize);
            let out = &mut rows[j * words..(j + 1) * words];
            for (w, (&a, &b)) in row.iter().zip(&scratch.mask).enumerate() {
                let mut word = a & b;
                while word != 0 {
                    let x = w * 64 + word.trailing_zeros() as usize;
                    let l = scratch.local_of[x] as usize;
                    out[l / 64] |= 1 << (l % 64);
                    word &= word - 1;
                }
            }
        }
        for &(u, _) in &local {
            scratch.local_of[u as usize] = u32::MAX;
            scratch.mask[u as usize / 64] &= !(1 << (u % 64));
        }
        let local = Local { global: local.iter().map(|&(u, _)| u).collect(), words, rows };
        let mut candidates = scratch.take_words(words);
        for l in 0..count {
            candidates[l / 64] |= 1 << (l % 64);
        }
        let mut clique = Vec::new();
        if count == 0 {
            self.record(&local, v as u32, &clique, owner);
        } else {
            self.expand(&local, v as u32, owner, &mut candidates, &mut clique, scratch);
        }
        scratch.words.push(candidates);
    }

    /// Depth-first branch and bound below `clique` (local indices) over `candidates`.
    fn expand(
        &self,
        local: &Local,
        root: u32,
        owner: u32,
        candidates: &mut [u64],
        clique: &mut Vec<u32>,
        scratch: &mut Scratch,
    ) {
        if self.stop.load(Ordering::Relaxed) {
            return;
        }
        scratch.nodes += 1;
        if scratch.nodes.is_multiple_of(NODES_PER_CLOCK_CHECK)
            && self.deadline.is_some_and(|d| Instant::now() >= d)
        {
            self.stop.store(true, Ordering::Relaxed);
            return;
        }
        // A candidate set that is itself a clique ends the branch without colouring it
        // again and again, one vertex per level (the low-outlier case: thousands of
        // mutually consistent inliers).
        if self.record_if_clique(local, root, owner, candidates, clique) {
            return;
        }
        let (mut order, mut colours) = scratch.lists.pop().unwrap_or_default();
        let mut uncoloured = scratch.take_words(local.words);
        let mut class = scratch.take_words(local.words);
        colour(local, candidates, &mut order, &mut colours, &mut uncoloured, &mut class);
        scratch.words.push(uncoloured);
        scratch.words.push(class);
        // The clique so far counts the root too.
        let base = clique.len() + 1;
        for idx in (0..order.len()).rev() {
            if self.beaten(base + colours[idx] as usize, owner) {
                break;
            }
            let u = order[idx] as usize;
            clique.push(u as u32);
            let mut child = scratch.take_words(local.words);
            let mut any = false;
            for ((c, &p), &r) in child.iter_mut().zip(candidates.iter()).zip(local.row(u)) {
                *c = p & r;
                any |= *c != 0;
            }
            if any {
                self.expand(local, root, owner, &mut child, clique, scratch);
            } else {
                self.record(local, root, clique, owner);
            }
            scratch.words.push(child);
            clique.pop();
            candidates[u / 64] &= !(1 << (u % 64));
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
        }
        scratch.lists.push((order, colours));
    }

    /// If `candidates` are pairwise adjacent, offers `root + clique + candidates` and returns
    /// true.
    fn record_if_clique(
        &self,
        local: &Local,
        root: u32,
        owner: u32,
        candidates: &[u64],
        clique: &[u32],
    ) -> bool {
        let count = popcount(candidates);
        let mut all = true;
        for_each_bit(candidates, |u| {
            if all {
                let inside: usize = local
                    .row(u)
                    .iter()
                    .zip(candidates)
                    .map(|(a, b)| (a & b).count_ones() as usize)
                    .sum();
                all = inside + 1 == count;
            }
        });
        if all {
            let mut members = clique.to_vec();
            for_each_bit(candidates, |u| members.push(u as u32));
            self.record(local, root, &members, owner);
        }
        all
    }

    /// Offers the maximal clique `root + clique` (local indices) as the best.
    fn record(&self, local: &Local, root: u32, clique: &[u32], owner: u32) {
        let packed = pack(clique.len() + 1, owner);
        if self.best.fetch_max(packed, Ordering::Relaxed) >= packed {
            return;
        }
        let mut members: Vec<u32> =
            clique.iter().map(|&l| local.global[l as usize]).chain([root]).collect();
        members.sort_unstable();
        let mut slot = self.clique.lock().unwrap_or_else(PoisonError::into_inner);
        if slot.as_ref().is_none_or(|(p, _)| *p < packed) {
            *slot = Some((packed, members));
        }
    }
}

/// Colours of a greedy sequential colouring (by index) of the vertices set in `mask`, on the
/// global rows; clears `mask`. A clique inside `mask` has at most this many members.
fn colour_count(graph: &ConsistencyGraph, mask: &mut [u64], class: &mut [u64]) -> usize {
    let (lo, hi) = nonzero_span(mask);
    let mut colours = 0;
    let mut first_word = lo;
    loop {
        while first_word < hi && mask[first_word] == 0 {
            first_word += 1;
        }
        if first_word >= hi {
            return colours;
        }
        colours += 1;
        class[first_word..hi].copy_from_slice(&mask[first_word..hi]);
        let mut w = first_word;
        while w < hi {
            let word = class[w];
            if word == 0 {
                w += 1;
                continue;
            }
            let v = w * 64 + word.trailing_zeros() as usize;
            mask[w] &= !(1 << (v % 64));
            class[w] &= !(1 << (v % 64));
            for (c, &r) in class[w..hi].iter_mut().zip(&graph.row(v)[w..hi]) {
                *c &= !r;
            }
        }
    }
}

/// Greedy sequential colouring of `candidates` in local index order: `order` lists the
/// vertices by non-decreasing colour, `colours` their colours (1-based). Any vertex of colour
/// `k` is the last of a clique of at most `k` among the vertices up to it.
fn colour(
    local: &Local,
    candidates: &[u64],
    order: &mut Vec<u32>,
    colours: &mut Vec<u32>,
    uncoloured: &mut [u64],
    class: &mut [u64],
) {
    order.clear();
    colours.clear();
    uncoloured.copy_from_slice(candidates);
    let mut k = 0u32;
    let mut first_word = 0;
    loop {
        while first_word < uncoloured.len() && uncoloured[first_word] == 0 {
            first_word += 1;
        }
        if first_word == uncoloured.len() {
            break;
        }
        k += 1;
        class.copy_from_slice(uncoloured);
        let mut w = first_word;
        while w < class.len() {
            let word = class[w];
            if word == 0 {
                w += 1;
                continue;
            }
            let v = w * 64 + word.trailing_zeros() as usize;
            uncoloured[w] &= !(1 << (v % 64));
            class[w] &= !(1 << (v % 64));
            for (c, &r) in class[w..].iter_mut().zip(&local.row(v)[w..]) {
                *c &= !r;
            }
            order.push(v as u32);
            colours.push(k);
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng as _, SeedableRng as _};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn random_graph(n: usize, p: f64, planted: &[u32], seed: u64) -> ConsistencyGraph {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut edges = Vec::new();
        for a in 0..n as u32 {
            for b in a + 1..n as u32 {
                if rng.random::<f64>() < p || (planted.contains(&a) && planted.contains(&b)) {
                    edges.push((a, b));
                }
            }
        }
        ConsistencyGraph::from_edges(n, &edges)
    }

    /// The clique number by brute force over subsets (small graphs only).
    fn brute_force(graph: &ConsistencyGraph) -> usize {
        let n = graph.len();
        let mut best = 0;
        for mask in 0u32..(1 << n) {
            let members: Vec<u32> = (0..n as u32).filter(|v| mask >> v & 1 == 1).collect();
            if members.len() > best && graph.is_clique(&members) {
                best = members.len();
            }
        }
        best
    }

    fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
    }

    #[test]
    fn exact_matches_brute_force_on_small_random_graphs() {
        for seed in 0..60 {
            let p = [0.3, 0.5, 0.7, 0.9][seed as usize % 4];
            let graph = random_graph(16, p, &[], seed);
            let found = max_clique(&graph, MaxCliqueMode::Exact, None);
            assert!(graph.is_clique(&found.clique), "seed {seed}");
            assert!(found.proven_maximum && !found.timed_out);
            assert_eq!(found.clique.len(), brute_force(&graph), "seed {seed}, p {p}");
            assert!(found.clique.windows(2).all(|w| w[0] < w[1]));
            let heuristic = max_clique(&graph, MaxCliqueMode::Heuristic, None);
            assert!(graph.is_clique(&heuristic.clique));
            assert!(heuristic.clique.len() <= found.clique.len());
            assert!(found.core_bound >= found.clique.len());
        }
    }

    #[test]
    fn finds_a_planted_clique_among_many_vertices() {
        let planted: Vec<u32> = (0..300).step_by(10).collect();
        let graph = random_graph(300, 0.2, &planted, 7);
        for mode in [MaxCliqueMode::Exact, MaxCliqueMode::Heuristic] {
            let found = max_clique(&graph, mode, None);
            assert_eq!(found.clique, planted, "{mode:?}");
        }
    }

    /// [`grow`] with every degree recounted from scratch at every step.
    fn grow_naive(graph: &ConsistencyGraph, v: usize) -> Vec<u32> {
        let mut candidates: Vec<usize> =
            (0..graph.len()).filter(|&u| graph.has_edge(v, u)).collect();
        let mut clique = vec![v as u32];
        while !candidates.is_empty() {
            let inside = |u: usize| candidates.iter().filter(|&&w| graph.has_edge(u, w)).count();
            let mut u = candidates[0];
            for &w in &candidates[1..] {
                if inside(w) > inside(u) {
                    u = w;
                }
            }
            clique.push(u as u32);
            candidates.retain(|&w| graph.has_edge(u, w));
        }
        clique.sort_unstable();
        clique
    }

    #[test]
    fn incremental_greedy_matches_the_naive_one() {
        for seed in 0..8 {
            let planted: Vec<u32> = (0..200).step_by(7).collect();
            let graph = random_graph(200, [0.1, 0.3, 0.5, 0.8][seed as usize % 4], &planted, seed);
            let mut scratch = GrowScratch::new(&graph);
            let never_cut = AtomicUsize::new(0);
            for v in (0..200).step_by(13) {
                let fast = grow(&graph, v, &mut scratch, &never_cut).unwrap();
                assert_eq!(fast, grow_naive(&graph, v), "seed {seed}, start {v}");
            }
        }
    }

    #[test]
    fn core_numbers_of_known_graphs() {
        // A 4-clique {0,1,2,3} with a tail 3–4–5.
        let edges = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3), (3, 4), (4, 5)];
        let graph = ConsistencyGraph::from_edges(7, &edges);
        let cores = core_decomposition(&graph);
        assert_eq!(cores.cores, [3, 3, 3, 3, 1, 1, 0]);
        let mut seen = cores.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..7).collect::<Vec<u32>>());
        let found = max_clique(&graph, MaxCliqueMode::Exact, None);
        assert_eq!(found.clique, [0, 1, 2, 3]);
        assert_eq!(found.core_bound, 4);
    }

    #[test]
    fn same_clique_on_one_and_two_threads() {
        // Many ties: a sparse random graph has many maximum cliques.
        for seed in 0..6 {
            let graph = random_graph(400, 0.3, &[], 100 + seed);
            let one = in_pool(1, || max_clique(&graph, MaxCliqueMode::Exact, None));
            let two = in_pool(2, || max_clique(&graph, MaxCliqueMode::Exact, None));
            let again = in_pool(2, || max_clique(&graph, MaxCliqueMode::Exact, None));
            assert_eq!(one, two, "seed {seed}");
            assert_eq!(two, again, "seed {seed}");
            let h1 = in_pool(1, || max_clique(&graph, MaxCliqueMode::Heuristic, None));
            let h2 = in_pool(2, || max_clique(&graph, MaxCliqueMode::Heuristic, None));
            assert_eq!(h1, h2);
        }
    }

    #[test]
    fn time_limit_stops_the_search_with_a_clique() {
        let graph = random_graph(1500, 0.6, &[], 9);
        let started = Instant::now();
        let found = max_clique(&graph, MaxCliqueMode::Exact, Some(Duration::from_millis(50)));
        let elapsed = started.elapsed();
        assert!(graph.is_clique(&found.clique));
        assert!(found.timed_out && !found.proven_maximum);
        assert!(found.clique.len() >= found.greedy_size);
        // Greedy pass plus at most a few nodes past the limit.
        assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    }

    #[test]
    fn degenerate_graphs() {
        let empty = ConsistencyGraph::from_edges(0, &[]);
        assert!(max_clique(&empty, MaxCliqueMode::Exact, None).clique.is_empty());
        let isolated = ConsistencyGraph::from_edges(5, &[]);
        assert_eq!(max_clique(&isolated, MaxCliqueMode::Exact, None).clique, [0]);
        let complete: Vec<(u32, u32)> =
            (0..40).flat_map(|a| (a + 1..40).map(move |b| (a, b))).collect();
        let graph = ConsistencyGraph::from_edges(40, &complete);
        let found = max_clique(&graph, MaxCliqueMode::Exact, None);
        assert_eq!(found.clique.len(), 40);
        assert!(found.proven_maximum);
    }
}
