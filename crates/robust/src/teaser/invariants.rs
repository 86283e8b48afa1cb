//! Translation-invariant measurements (TIMs): differences of two correspondences' points,
//! which no translation changes (SPEC §5 steps 1 and 4).
//!
//! A TIM is named by its pair `(root, leaf)` of correspondence indices and equals
//! `p[leaf] − p[root]` on each side.

use nalgebra::{Point3, Vector3};

/// The pairs of the chain graph over a clique sorted ascending: `(k_i, k_{i+1})` for
/// consecutive members, closed by `(k_{m−1}, k_0)`. A clique of one member gives one pair
/// `(k_0, k_0)` (a zero TIM), none gives none.
pub fn chain_pairs(clique: &[u32]) -> Vec<(u32, u32)> {
    let m = clique.len();
    (0..m).map(|i| (clique[i], clique[(i + 1) % m])).collect()
}

/// The pairs of the complete graph over a clique: `(k_i, k_j)` for every `i < j`, in
/// lexicographic order: `m(m−1)/2` pairs.
pub fn complete_pairs(clique: &[u32]) -> Vec<(u32, u32)> {
    let m = clique.len();
    let mut pairs = Vec::with_capacity(m * m.saturating_sub(1) / 2);
    for (i, &a) in clique.iter().enumerate() {
        pairs.extend(clique[i + 1..].iter().map(|&b| (a, b)));
    }
    pairs
}

/// The TIMs `points[leaf] − points[root]` of `pairs`. Indices must be in range (the pairs
/// come from a clique of the same correspondence set).
pub fn tims(points: &[Point3<f64>], pairs: &[(u32, u32)]) -> Vec<Vector3<f64>> {
    pairs.iter().map(|&(root, leaf)| points[leaf as usize] - points[root as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_closes_the_loop_and_complete_lists_every_pair() {
        assert_eq!(chain_pairs(&[2, 5, 9]), [(2, 5), (5, 9), (9, 2)]);
        assert_eq!(chain_pairs(&[4]), [(4, 4)]);
        assert!(chain_pairs(&[]).is_empty());
        assert_eq!(complete_pairs(&[1, 3, 4]), [(1, 3), (1, 4), (3, 4)]);
        assert_eq!(complete_pairs(&(0..10).collect::<Vec<_>>()).len(), 45);
        let points = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 2.0, 3.0)];
        assert_eq!(
            tims(&points, &[(0, 1), (1, 0)]),
            [Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, -2.0, -3.0)]
        );
    }
}
