//! Ray casting against triangle meshes: a bounding-volume hierarchy over the triangles
//! (median split on the longest axis of the centroids' box) and the Möller–Trumbore test,
//! for the simulated sensors of [`crate::synthetic`].
//!
//! Written here because the one maintained crate for it (parry3d) is not among this
//! workspace's dependencies; the sensors need nothing but the nearest hit along a ray.

use nalgebra::{Point3, Vector3};

use crate::error::{Error, Result};

/// Triangles per leaf: below this a split costs more box tests than it saves.
const LEAF_TRIANGLES: usize = 4;
/// Hits closer than this are the ray's own origin.
const EPS: f64 = 1e-9;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Aabb {
    lo: Point3<f64>,
    hi: Point3<f64>,
}

impl Aabb {
    fn empty() -> Self {
        Self { lo: Point3::from([f64::INFINITY; 3]), hi: Point3::from([f64::NEG_INFINITY; 3]) }
    }

    fn grow(&mut self, p: &Point3<f64>) {
        self.lo = self.lo.inf(p);
        self.hi = self.hi.sup(p);
    }

    /// Entry distance of the ray `o + t·d` (`inv_d` = 1 / d) if it meets the box before `t_max`.
    fn entry(&self, o: &Point3<f64>, inv_d: &Vector3<f64>, t_max: f64) -> Option<f64> {
        let (mut t0, mut t1) = (0.0f64, t_max);
        for a in 0..3 {
            if inv_d[a].is_infinite() {
                // Parallel to this slab: inside it everywhere or nowhere (and 0 · ∞ would be
                // NaN on its faces).
                if o[a] < self.lo[a] || o[a] > self.hi[a] {
                    return None;
                }
                continue;
            }
            let (ta, tb) = ((self.lo[a] - o[a]) * inv_d[a], (self.hi[a] - o[a]) * inv_d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        (t0 <= t1).then_some(t0)
    }
}

/// A node: an inner node's children are `first` and `first + 1` in the node array; a leaf's
/// triangles are `order[first .. first + count]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    bounds: Aabb,
    first: u32,
    count: u32,
}

/// A triangle mesh prepared for nearest-hit ray queries.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshBvh {
    triangles: Vec<[Point3<f64>; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

impl MeshBvh {
    /// Builds the hierarchy over `triangles` (indices into `vertices`); degenerate triangles
    /// are kept and never hit.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for no triangle, an index out of range, a non-finite
    /// vertex, or more than `u32::MAX` triangles.
    pub fn new(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Result<Self> {
        let bad = |value: String, reason: &'static str| Error::InvalidParameter {
            op: "MeshBvh::new",
            name: "mesh",
            value,
            reason,
        };
        if triangles.is_empty() || u32::try_from(triangles.len()).is_err() {
            return Err(bad(triangles.len().to_string(), "needs 1 to u32::MAX triangles"));
        }
        if vertices.iter().any(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(bad("non-finite vertex".into(), "every vertex must be finite"));
        }
        let corners = triangles
            .iter()
            .map(|t| {
                let v = |i: u32| vertices.get(i as usize).copied();
                match (v(t[0]), v(t[1]), v(t[2])) {
                    (Some(a), Some(b), Some(c)) => Ok([a, b, c]),
                    _ => Err(bad(format!("{t:?}"), "every index must name a vertex")),
                }
            })
            .collect::<Result<Vec<_>>>()?;
        let mut bvh = Self {
            order: (0..corners.len() as u32).collect(),
            triangles: corners,
            nodes: Vec::new(),
        };
        bvh.nodes.push(Node { bounds: Aabb::empty(), first: 0, count: bvh.order.len() as u32 });
        bvh.split(0);
        Ok(bvh)
    }

    /// The unit cube `[0, 1]³` as 12 triangles (a fixture for tests and examples).
    pub fn unit_cube() -> Self {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| Point3::new(f64::from(i & 1), f64::from((i >> 1) & 1), f64::from(i >> 2)))
            .collect();
        let faces =
            [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
        let t: Vec<[u32; 3]> =
            faces.iter().flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]]).collect();
        // Eight finite vertices and in-range indices: construction cannot fail.
        Self::new(&v, &t).unwrap_or_else(|_| unreachable!("the unit cube is a valid mesh"))
    }

    /// The box holding every vertex: (lowest corner, highest corner).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (self.nodes[0].bounds.lo, self.nodes[0].bounds.hi)
    }

    /// The triangles' corners (each vertex once per triangle it belongs to).
    pub fn vertices(&self) -> impl Iterator<Item = &Point3<f64>> {
        self.triangles.iter().flatten()
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Never true: a hierarchy holds at least one triangle.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Sets node `n`'s box and splits it until its leaves hold at most [`LEAF_TRIANGLES`].
    /// Iterative, so that a degenerate mesh cannot exhaust the stack.
    fn split(&mut self, root: usize) {
        let mut stack = vec![root];
        while let Some(n) = stack.pop() {
            let Node { first, count, .. } = self.nodes[n];
            let range = first as usize..(first + count) as usize;
            let mut bounds = Aabb::empty();
            let mut centres = Aabb::empty();
            for &t in &self.order[range.clone()] {
                let tri = &self.triangles[t as usize];
                tri.iter().for_each(|p| bounds.grow(p));
                centres.grow(&centroid(tri));
            }
            self.nodes[n].bounds = bounds;
            if (count as usize) <= LEAF_TRIANGLES {
                continue;
            }
            let extent = centres.hi - centres.lo;
            let axis = extent.imax();
            if extent[axis] <= 0.0 {
                // Every centroid coincides: no split separates them.
                continue;
            }
            let mid = range.start + range.len() / 2;
            let triangles = &self.triangles;
            self.order[range.clone()].select_nth_unstable_by(mid - range.start, |a, b| {
                let ca = centroid(&triangles[*a as usize])[axis];
                let cb = centroid(&triangles[*b as usize])[axis];
                ca.total_cmp(&cb)
            });
            let left = self.nodes.len();
            let half = (mid - range.start) as u32;
            self.nodes.push(Node { bounds: Aabb::empty(), first, count: half });
            self.nodes.push(Node {
                bounds: Aabb::empty(),
                first: first + half,
                count: count - half,
            });
            self.nodes[n] = Node { bounds, first: left as u32, count: 0 };
            stack.push(left);
            stack.push(left + 1);
        }
    }

    /// Distance along the ray `origin + t·dir` to the nearest triangle, `t > 0`, in units of
    /// `dir`'s length; `None` if the ray misses the mesh.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let inv_d = dir.map(|v| 1.0 / v);
        let mut best = f64::INFINITY;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = self.nodes[n];
            if node.bounds.entry(origin, &inv_d, best).is_none() {
                continue;
            }
            if node.count == 0 {
                stack.push(node.first as usize);
                stack.push(node.first as usize + 1);
                continue;
            }
            for &t in &self.order[node.first as usize..(node.first + node.count) as usize] {
                if let Some(hit) = triangle_hit(&self.triangles[t as usize], origin, dir) {
                    best = best.min(hit);
                }
            }
        }
        best.is_finite().then_some(best)
    }
}

fn centroid(t: &[Point3<f64>; 3]) -> Point3<f64> {
    Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0)
}

/// Möller–Trumbore: the ray parameter of the hit with triangle `t`, either side.
fn triangle_hit(t: &[Point3<f64>; 3], o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-15 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let hit = e2.dot(&q) * inv;
    (hit > EPS).then_some(hit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_hit_of_a_cube_from_outside_and_inside() {
        let c = MeshBvh::unit_cube();
        let t = c.cast(&Point3::new(-2.0, 0.5, 0.5), &Vector3::x()).unwrap();
        assert!((t - 2.0).abs() < 1e-12, "{t}");
        let t = c.cast(&Point3::new(0.3, 0.5, 0.5), &Vector3::x()).unwrap();
        assert!((t - 0.7).abs() < 1e-12, "{t}");
        assert!(c.cast(&Point3::new(-2.0, 2.0, 0.5), &Vector3::x()).is_none());
        assert!(c.cast(&Point3::new(-2.0, 0.5, 0.5), &-Vector3::x()).is_none());
        let (lo, hi) = c.bounds();
        assert_eq!((lo, hi), (Point3::origin(), Point3::new(1.0, 1.0, 1.0)));
    }

    #[test]
    fn the_hierarchy_agrees_with_testing_every_triangle() {
        // A height field of 2 × 40 × 40 triangles: deep enough for several levels.
        let n = 41u32;
        let v: Vec<Point3<f64>> = (0..n * n)
            .map(|i| {
                let (x, y) = (f64::from(i % n) * 0.05, f64::from(i / n) * 0.05);
                Point3::new(x, y, (x * 3.0).sin() * (y * 2.0).cos() * 0.3)
            })
            .collect();
        let tris: Vec<[u32; 3]> = (0..n - 1)
            .flat_map(|r| (0..n - 1).map(move |c| (r, c)))
            .flat_map(|(r, c)| {
                let i = r * n + c;
                [[i, i + 1, i + n + 1], [i, i + n + 1, i + n]]
            })
            .collect();
        let bvh = MeshBvh::new(&v, &tris).unwrap();
        assert!(bvh.nodes.len() > 100);
        let corners: Vec<_> = tris.iter().map(|t| t.map(|i| v[i as usize])).collect();
        for k in 0..200 {
            let f = f64::from(k);
            let o = Point3::new((f * 0.37).fract() * 2.0, (f * 0.61).fract() * 2.0, 1.0);
            let d = Vector3::new((f * 0.13).sin() * 0.3, (f * 0.7).cos() * 0.3, -1.0).normalize();
            let brute = corners.iter().filter_map(|t| triangle_hit(t, &o, &d)).reduce(f64::min);
            assert_eq!(bvh.cast(&o, &d), brute, "ray {k}");
        }
    }

    #[test]
    fn bad_meshes_are_errors() {
        let v = [Point3::origin(), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)];
        assert!(MeshBvh::new(&v, &[]).is_err());
        assert!(MeshBvh::new(&v, &[[0, 1, 3]]).is_err());
        let nan = [Point3::new(f64::NAN, 0.0, 0.0), v[1], v[2]];
        assert!(MeshBvh::new(&nan, &[[0, 1, 2]]).is_err());
        // A degenerate triangle is kept and never hit.
        let flat = MeshBvh::new(&v, &[[0, 1, 1]]).unwrap();
        assert!(flat.cast(&Point3::new(0.2, 0.0, 1.0), &-Vector3::z()).is_none());
    }
}
