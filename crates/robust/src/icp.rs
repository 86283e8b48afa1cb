//! Iterative closest point refinement, after Open3D's `RegistrationICP`.
//!
//! ## Algorithm
//! A KD-tree is built on the target once. Each iteration maps the source by the current
//! transform, pairs every source point with its nearest target point if that lies within
//! [`IcpConfig::max_correspondence_distance_m`] (in parallel over source points), solves for an
//! increment and composes it on the left: `T ← ΔT · T`. Fitness (paired fraction of the source)
//! and inlier RMSE are recomputed after each step; the run has converged when both changed by
//! less than their thresholds.
//!
//! - **Point-to-point**: `ΔT` is [`crate::kabsch()`] on the pairs.
//! - **Point-to-plane**: minimises `Σ ((ΔT p − q) · n_q)²` linearised around the identity,
//!   `J = [((p − c) × n)ᵀ, nᵀ]`, `r = (p − q) · n`, by the 6×6 normal equations
//!   `(Σ JᵀJ) x = −Σ Jᵀ r` (Cholesky, LU as fallback) in f64. The rotation part `ω` becomes the
//!   proper rotation `exp(ω)`, not the first-order `I + [ω]×`.
//!
//! ## Departure from Open3D
//! The point-to-plane system is linearised about the centroid `c` of the paired source points
//! rather than the origin: the lever arm `p × n` of scans far from the origin makes Open3D's
//! system ill-conditioned, while the centred one is not. The optimum is the same.

use msreg_geometry::PointCloud;
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::ports::{Refinement, Refiner};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::kabsch::fit_unchecked;

/// The error ICP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    /// Distance between paired points; needs nothing but positions, converges slowly on smooth
    /// surfaces (points slide along them).
    PointToPoint,
    /// Distance from a source point to the tangent plane of its target point; needs target
    /// normals, converges in far fewer iterations.
    PointToPlane,
}

/// Configuration of [`Icp`]. Start from a preset; adjust with struct-update syntax.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpConfig {
    /// The error minimised.
    pub method: IcpMethod,
    /// A source point is paired only with a nearest target point within this distance,
    /// metres. Positive and finite.
    pub max_correspondence_distance_m: f64,
    /// Most increments computed; 0 only evaluates the initial transform.
    pub max_iterations: usize,
    /// Convergence threshold on the change of fitness between two iterations (a fraction of
    /// the source, so unitless). Open3D's name, and like Open3D the *absolute* change is
    /// compared. Finite and non-negative.
    pub relative_fitness: f64,
    /// Convergence threshold on the change of inlier RMSE between two iterations, metres.
    /// Open3D's name, and like Open3D the *absolute* change is compared: a relative test never
    /// fires on exact data, whose RMSE shrinks geometrically towards zero. Finite and
    /// non-negative.
    pub relative_rmse: f64,
}

impl IcpConfig {
    /// Point-to-point with Open3D's `ICPConvergenceCriteria` defaults: 30 iterations, both
    /// thresholds 1e-6.
    pub fn point_to_point(max_correspondence_distance_m: f64) -> Self {
        Self {
            method: IcpMethod::PointToPoint,
            max_correspondence_distance_m,
            max_iterations: 30,
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
        }
    }

    /// Point-to-plane with Open3D's `ICPConvergenceCriteria` defaults: 30 iterations, both
    /// thresholds 1e-6.
    pub fn point_to_plane(max_correspondence_distance_m: f64) -> Self {
        Self {
            method: IcpMethod::PointToPlane,
            ..Self::point_to_point(max_correspondence_distance_m)
        }
    }

    /// Checks every field against the range its documentation states.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let d = self.max_correspondence_distance_m;
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::InvalidConfig {
                name: "IcpConfig::max_correspondence_distance_m",
                value: d.to_string(),
                reason: "must be positive and finite",
            });
        }
        for (name, value) in [
            ("IcpConfig::relative_fitness", self.relative_fitness),
            ("IcpConfig::relative_rmse", self.relative_rmse),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::InvalidConfig {
                    name,
                    value: value.to_string(),
                    reason: "must be finite and non-negative",
                });
            }
        }
        Ok(())
    }
}

/// ICP, implementing [`Refiner`]. See the [module documentation](self).
#[derive(Debug, Clone, PartialEq)]
pub struct Icp {
    config: IcpConfig,
}

impl Icp {
    /// An ICP refiner with a validated configuration.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`IcpConfig::validate`] reports it.
    pub fn new(config: IcpConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &IcpConfig {
        &self.config
    }
}

impl Refiner for Icp {
    type Error = Error;

    /// Refines `t_tgt_from_src_init` by ICP.
    ///
    /// The result's fitness and RMSE are those of the returned transform. When an increment
    /// cannot be computed (fewer than 3 pairs, a degenerate configuration such as a plane
    /// sliding on itself under point-to-plane), the run stops with the transform reached so far
    /// and `converged == false`; that is a property of the data, not an error.
    ///
    /// # Errors
    /// - [`Error::EmptyCloud`] if either cloud is empty;
    /// - [`Error::MissingAttribute`] for point-to-plane without target normals;
    /// - [`Error::InvalidInput`] for a non-finite source coordinate, target normal or initial
    ///   transform, or a source of more than `u32::MAX` points;
    /// - [`Error::Geometry`] if the target cannot be indexed (a non-finite coordinate).
    fn refine(
        &self,
        src: &PointCloud,
        tgt: &PointCloud,
        t_tgt_from_src_init: &Isometry3<f64>,
    ) -> Result<Refinement> {
        const OP: &str = "Icp::refine";
        let config = &self.config;
        if src.is_empty() {
            return Err(Error::EmptyCloud { op: OP, which: "source" });
        }
        if tgt.is_empty() {
            return Err(Error::EmptyCloud { op: OP, which: "target" });
        }
        let normals = match config.method {
            IcpMethod::PointToPoint => None,
            IcpMethod::PointToPlane => Some(
                tgt.normals()
                    .ok_or(Error::MissingAttribute { op: OP, attribute: "target normals" })?,
            ),
        };
        if let Some(bad) = normals.into_iter().flatten().find(|n| !n.iter().all(|v| v.is_finite()))
        {
            return Err(Error::InvalidInput {
                op: OP,
                name: "target normal",
                value: format!("{:?}", bad.as_slice()),
                reason: "every component must be finite",
            });
        }
        if u32::try_from(src.len()).is_err() {
            return Err(Error::InvalidInput {
                op: OP,
                name: "source cloud",
                value: src.len().to_string(),
                reason: "pairs are indexed by u32: at most u32::MAX points",
            });
        }
        if let Some(bad) = src.positions().iter().find(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(Error::InvalidInput {
                op: OP,
                name: "source point",
                value: format!("{:?}", bad.coords.as_slice()),
                reason: "every coordinate must be finite",
            });
        }
        let init = t_tgt_from_src_init.to_homogeneous();
        if !init.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidInput {
                op: OP,
                name: "initial transform",
                value: format!("{init}"),
                reason: "every entry must be finite",
            });
        }

        let tree = KdTree3::new(tgt.positions())?;
        let problem = Problem {
            src: src.positions().iter().map(|p| p.cast::<f64>()).collect(),
            tgt: tgt.positions(),
            tree,
            max_distance_sq: config.max_correspondence_distance_m.powi(2),
        };

        let mut t = *t_tgt_from_src_init;
        let mut pairs = problem.pairs(&t);
        let (mut fitness, mut rmse) = problem.stats(&pairs);
        let mut converged = false;
        let mut iterations = 0;
        while iterations < config.max_iterations {
            let update = match normals {
                None => problem.point_to_point_step(&t, &pairs),
                Some(normals) => problem.point_to_plane_step(&t, &pairs, normals),
            };
            let Some(update) = update else { break };
            t = update * t;
            // Composing unit quaternions drifts off the unit sphere by rounding.
            t.rotation = UnitQuaternion::new_normalize(t.rotation.into_inner());
            iterations += 1;
            pairs = problem.pairs(&t);
            let (new_fitness, new_rmse) = problem.stats(&pairs);
            let settled = (new_fitness - fitness).abs() < config.relative_fitness
                && (new_rmse - rmse).abs() < config.relative_rmse;
            (fitness, rmse) = (new_fitness, new_rmse);
            if settled {
                converged = true;
                break;
            }
        }
        tracing::debug!(iterations, converged, fitness, rmse, "icp finished");
        Ok(Refinement { t_tgt_from_src: t, converged, iterations, fitness, inlier_rmse_m: rmse })
    }
}

/// A source point paired with a target point: `(source index, target index, distance²)`.
type Pair = (u32, u32, f64);

struct Problem<'a> {
    src: Vec<Point3<f64>>,
    tgt: &'a [Point3<f32>],
    tree: KdTree3,
    max_distance_sq: f64,
}

impl Problem<'_> {
    /// The nearest target point of every mapped source point, where within the distance, in
    /// source order (so the sums below do not depend on the thread count).
    fn pairs(&self, t: &Isometry3<f64>) -> Vec<Pair> {
        let found: Vec<Option<Pair>> = self
            .src
            .par_iter()
            .with_min_len(256)
            .enumerate()
            .map(|(i, p)| {
                let p = t * p;
                let nearest = self.tree.nearest(&p.cast::<f32>());
                // The tree ranks in f32; the distance is recomputed in f64 for the RMSE.
                let q = self.tgt[nearest.index as usize].cast::<f64>();
                let d2 = (p - q).norm_squared();
                // `refine` checked that source indices fit in u32.
                (d2 <= self.max_distance_sq).then_some((i as u32, nearest.index, d2))
            })
            .collect();
        found.into_iter().flatten().collect()
    }

    /// `(fitness, inlier RMSE)` of a pairing.
    fn stats(&self, pairs: &[Pair]) -> (f64, f64) {
        if pairs.is_empty() {
            return (0.0, 0.0);
        }
        let sum: f64 = pairs.iter().map(|p| p.2).sum();
        (pairs.len() as f64 / self.src.len() as f64, (sum / pairs.len() as f64).sqrt())
    }

    fn point_to_point_step(&self, t: &Isometry3<f64>, pairs: &[Pair]) -> Option<Isometry3<f64>> {
        if pairs.len() < 3 {
            return None;
        }
        let p: Vec<_> = pairs.iter().map(|&(i, _, _)| t * self.src[i as usize]).collect();
        let q: Vec<_> = pairs.iter().map(|&(_, j, _)| self.tgt[j as usize].cast::<f64>()).collect();
        fit_unchecked("icp point-to-point", &p, &q, None).ok()
    }

    fn point_to_plane_step(
        &self,
        t: &Isometry3<f64>,
        pairs: &[Pair],
        normals: &[Vector3<f32>],
    ) -> Option<Isometry3<f64>> {
        // Six unknowns need at least six constraints.
        if pairs.len() < 6 {
            return None;
        }
        let mapped: Vec<_> = pairs.iter().map(|&(i, _, _)| t * self.src[i as usize]).collect();
        let centroid =
            mapped.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords) / mapped.len() as f64;
        let mut a = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for (p, &(_, j, _)) in mapped.iter().zip(pairs) {
            let q = self.tgt[j as usize].cast::<f64>();
            let n = normals[j as usize].cast::<f64>();
            let r = (p - q).dot(&n);
            let lever = (p.coords - centroid).cross(&n);
            let jac = Vector6::new(lever.x, lever.y, lever.z, n.x, n.y, n.z);
            a += jac * jac.transpose();
            g += jac * r;
        }
        let rhs = -g;
        let x = a.cholesky().map(|c| c.solve(&rhs)).or_else(|| a.lu().solve(&rhs))?;
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]));
        let step = Vector3::new(x[3], x[4], x[5]);
        // p' = R (p − c) + c + step.
        let translation = centroid - rotation * centroid + step;
        Some(Isometry3::from_parts(Translation3::from(translation), rotation))
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::transform::{rotation_error_deg, translation_error_m};

    use super::*;
    use crate::testkit::height_field;

    /// 5° about a skew axis and 5 cm.
    fn small_motion() -> Isometry3<f64> {
        Isometry3::new(
            Vector3::new(0.03, -0.03, 0.025),
            Vector3::new(1.0, 2.0, 3.0).normalize() * 5f64.to_radians(),
        )
    }

    /// A target surface and the source it becomes under the inverse of `truth`.
    fn surface_pair(truth: &Isometry3<f64>) -> (PointCloud, PointCloud) {
        // ±0.5 m of relief over 2 m: with shallower relief point-to-point locks onto a grid-
        // aliased local minimum (1–2°, ~1 cm RMSE) from this start.
        let tgt = height_field(1.0, 0.02, 0.5).unwrap();
        let src = tgt.transformed(&truth.inverse());
        (src, tgt)
    }

    fn refine(config: IcpConfig, src: &PointCloud, tgt: &PointCloud) -> Refinement {
        Icp::new(config).unwrap().refine(src, tgt, &Isometry3::identity()).unwrap()
    }

    #[test]
    fn both_methods_recover_a_small_motion() {
        let truth = small_motion();
        let (src, tgt) = surface_pair(&truth);
        let mut iterations = Vec::new();
        for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
            let config =
                IcpConfig { method, max_iterations: 200, ..IcpConfig::point_to_point(0.2) };
            let r = refine(config, &src, &tgt);
            let rot = rotation_error_deg(&r.t_tgt_from_src, &truth);
            let trans = translation_error_m(&r.t_tgt_from_src, &truth);
            let context =
                format!("{method:?}: {rot:.4}°, {trans:.5} m, {} iterations", r.iterations);
            assert!(r.converged, "{context}");
            assert!(rot < 0.1 && trans < 0.001, "{context}");
            assert!(r.fitness > 0.99 && r.inlier_rmse_m < 0.001, "{context}");
            iterations.push(r.iterations);
        }
        assert!(
            iterations[1] < iterations[0],
            "point-to-plane {} vs point-to-point {} iterations",
            iterations[1],
            iterations[0]
        );
    }

    #[test]
    fn refines_from_a_perturbed_guess_far_from_the_origin() {
        // Scan-like world coordinates: the centred point-to-plane system stays well posed.
        let offset = Isometry3::translation(250.0, -120.0, 30.0);
        let truth = small_motion();
        let (src, tgt) = surface_pair(&truth);
        let tgt = tgt.transformed(&offset);
        let src = src.transformed(&offset);
        let truth = offset * truth * offset.inverse();
        // Perturb about the data, not about the far-away origin.
        let perturbation = Isometry3::new(Vector3::new(0.01, 0.0, -0.01), Vector3::z() * 0.02);
        let guess = truth * offset * perturbation * offset.inverse();
        let icp = Icp::new(IcpConfig::point_to_plane(0.1)).unwrap();
        let r = icp.refine(&src, &tgt, &guess).unwrap();
        // f32 positions at 250 m resolve about 15 µm.
        assert!(rotation_error_deg(&r.t_tgt_from_src, &truth) < 0.1);
        assert!(translation_error_m(&r.t_tgt_from_src, &truth) < 0.002);
    }

    #[test]
    fn identical_results_on_one_and_two_threads() {
        let truth = small_motion();
        let (src, tgt) = surface_pair(&truth);
        let icp = Icp::new(IcpConfig::point_to_plane(0.2)).unwrap();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| icp.refine(&src, &tgt, &Isometry3::identity()))
                .unwrap()
        };
        assert_eq!(run(1), run(2));
    }

    /// The pipeline orients no normal that ICP alone reads: that is sound only while the
    /// point-to-plane result does not depend on their signs.
    #[test]
    fn point_to_plane_ignores_the_signs_of_the_normals() {
        let (src, tgt) = surface_pair(&small_motion());
        let normals = tgt.normals().unwrap();
        let flipped: Vec<_> =
            normals.iter().enumerate().map(|(i, n)| if i % 3 == 0 { -n } else { *n }).collect();
        let tgt_flipped = PointCloud::new(tgt.positions().to_vec()).with_normals(flipped).unwrap();
        let config = IcpConfig::point_to_plane(0.2);
        let (a, b) = (refine(config.clone(), &src, &tgt), refine(config, &src, &tgt_flipped));
        assert!(a.converged && a.iterations > 1);
        assert_eq!(a, b);
    }

    #[test]
    fn point_to_plane_needs_target_normals() {
        let (src, tgt) = surface_pair(&small_motion());
        let bare = PointCloud::new(tgt.positions().to_vec());
        let icp = Icp::new(IcpConfig::point_to_plane(0.2)).unwrap();
        assert!(matches!(
            icp.refine(&src, &bare, &Isometry3::identity()),
            Err(Error::MissingAttribute { attribute: "target normals", .. })
        ));
        // Point-to-point does not need them.
        let r = refine(IcpConfig::point_to_point(0.2), &src, &bare);
        assert!(r.fitness > 0.9);
    }

    #[test]
    fn rejects_empty_and_non_finite_inputs() {
        let (src, tgt) = surface_pair(&small_motion());
        let icp = Icp::new(IcpConfig::point_to_point(0.2)).unwrap();
        let id = Isometry3::identity();
        let empty = PointCloud::default();
        assert!(matches!(
            icp.refine(&empty, &tgt, &id),
            Err(Error::EmptyCloud { which: "source", .. })
        ));
        assert!(matches!(
            icp.refine(&src, &empty, &id),
            Err(Error::EmptyCloud { which: "target", .. })
        ));
        let nan = PointCloud::new(vec![Point3::new(f32::NAN, 0.0, 0.0)]);
        assert!(matches!(icp.refine(&nan, &tgt, &id), Err(Error::InvalidInput { .. })));
        assert!(matches!(icp.refine(&src, &nan, &id), Err(Error::Geometry(_))));
        let mut bad_init = id;
        bad_init.translation.x = f64::NAN;
        assert!(icp.refine(&src, &tgt, &bad_init).is_err());
    }

    #[test]
    fn no_overlap_stops_without_converging() {
        let (src, tgt) = surface_pair(&small_motion());
        let far = Isometry3::translation(100.0, 0.0, 0.0);
        for config in [IcpConfig::point_to_point(0.2), IcpConfig::point_to_plane(0.2)] {
            let r = Icp::new(config).unwrap().refine(&src, &tgt, &far).unwrap();
            assert!(!r.converged);
            assert_eq!(r.iterations, 0);
            assert_eq!(r.fitness, 0.0);
            assert_eq!(r.t_tgt_from_src, far);
        }
    }

    #[test]
    fn config_validation() {
        assert!(IcpConfig::point_to_point(0.05).validate().is_ok());
        assert!(IcpConfig::point_to_plane(0.05).validate().is_ok());
        let bad = [
            IcpConfig::point_to_plane(0.0),
            IcpConfig::point_to_plane(f64::INFINITY),
            IcpConfig { relative_fitness: -1.0, ..IcpConfig::point_to_plane(0.05) },
            IcpConfig { relative_rmse: f64::NAN, ..IcpConfig::point_to_plane(0.05) },
        ];
        for config in bad {
            assert!(matches!(config.validate(), Err(Error::InvalidConfig { .. })));
            assert!(Icp::new(config).is_err());
        }
    }
}
