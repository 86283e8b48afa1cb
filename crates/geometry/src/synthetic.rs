//! Procedural indoor scenes and a simulated depth sensor: registration problems with exactly
//! known poses and no data download (the `demo`, tests and benchmarks).
//!
//! A scene is a room (the inside of an axis-aligned box: floor, ceiling, four walls) furnished
//! with boxes rotated about the vertical axis, vertical cylinders and, optionally, triangle
//! meshes placed on the floor ([`IndoorScene::place_meshes`]); an [`ObjectScene`] is one mesh
//! alone in space, as a turntable scanner sees an object. Two sensors cast one ray per
//! sample and keep the nearest hit, with Gaussian range noise: a pinhole depth camera
//! (camera frame: x right, y down, z forward) and a spinning multi-beam laser scanner (sensor
//! frame: x forward, z up), whose rings give the banded density of outdoor scans.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::raycast::MeshBvh;

/// A box standing on the floor, rotated by `yaw_rad` about the vertical (z) axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Centre of the box, metres (world frame, z up).
    pub center: Point3<f64>,
    /// Half extents along the box's own axes, metres.
    pub half_extents_m: Vector3<f64>,
    /// Rotation about z, radians.
    pub yaw_rad: f64,
}

/// A vertical cylinder standing on `base_z_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneCylinder {
    /// Axis position (x, y), metres.
    pub axis_xy: [f64; 2],
    /// Radius, metres.
    pub radius_m: f64,
    /// Bottom and top heights, metres.
    pub z_range_m: [f64; 2],
}

/// A triangle mesh placed in a scene: `world = pose · (scale · mesh)`.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneMesh {
    /// The mesh in its own frame (shared between the scenes that place it).
    pub mesh: Arc<MeshBvh>,
    /// Uniform scale applied in the mesh's frame.
    pub scale: f64,
    /// Rotation and position in the world.
    pub pose: Isometry3<f64>,
}

impl SceneMesh {
    fn cast(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        // In the mesh's unscaled frame the ray keeps its direction and its length shrinks by
        // the scale, so a hit at t there is a hit at t in the world's units too.
        let local_o = self.pose.inverse_transform_point(o) / self.scale;
        let local_d = self.pose.inverse_transform_vector(d) / self.scale;
        self.mesh.cast(&local_o, &local_d)
    }
}

/// A furnished room, z up.
#[derive(Debug, Clone, PartialEq)]
pub struct IndoorScene {
    /// Room size along x, y, z, metres; the room spans `[0, size]` on each axis.
    pub room_size_m: Vector3<f64>,
    /// Furniture boxes.
    pub boxes: Vec<SceneBox>,
    /// Pillars and bins.
    pub cylinders: Vec<SceneCylinder>,
    /// Objects (empty in [`IndoorScene::random`]; see [`IndoorScene::place_meshes`]).
    pub meshes: Vec<SceneMesh>,
}

impl IndoorScene {
    /// A random room of 5–7 m × 4–6 m × 2.6–3 m with 6–9 boxes and 2–4 cylinders, from `seed`.
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let room = Vector3::new(
            rng.random_range(5.0..7.0),
            rng.random_range(4.0..6.0),
            rng.random_range(2.6..3.0),
        );
        let boxes = (0..rng.random_range(6..10))
            .map(|_| {
                let half = Vector3::new(
                    rng.random_range(0.15..0.7),
                    rng.random_range(0.15..0.6),
                    rng.random_range(0.1..0.9),
                );
                SceneBox {
                    center: Point3::new(
                        rng.random_range(0.8..room.x - 0.8),
                        rng.random_range(0.8..room.y - 0.8),
                        half.z,
                    ),
                    half_extents_m: half,
                    yaw_rad: rng.random_range(0.0..std::f64::consts::PI),
                }
            })
            .collect();
        let cylinders = (0..rng.random_range(2..5))
            .map(|_| SceneCylinder {
                axis_xy: [rng.random_range(0.6..room.x - 0.6), rng.random_range(0.6..room.y - 0.6)],
                radius_m: rng.random_range(0.08..0.3),
                z_range_m: [0.0, rng.random_range(0.5..room.z)],
            })
            .collect();
        Self { room_size_m: room, boxes, cylinders, meshes: Vec::new() }
    }

    /// Adds `count` objects drawn from `library` (with replacement), each under a uniformly
    /// random rotation, scaled so that its bounding box's diagonal is drawn from
    /// `diagonal_m`, standing on the floor (its lowest vertex at z = 0) at least 0.5 m from
    /// the walls; all of it from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an empty library with `count > 0`, a size range that
    /// is empty or not positive, or a mesh whose bounding box has no extent.
    pub fn place_meshes(
        &mut self,
        library: &[Arc<MeshBvh>],
        count: usize,
        diagonal_m: std::ops::Range<f64>,
        seed: u64,
    ) -> Result<()> {
        if count == 0 {
            return Ok(());
        }
        let sizes_ok = diagonal_m.start > 0.0 && diagonal_m.start < diagonal_m.end;
        if !(sizes_ok && diagonal_m.end.is_finite()) {
            return Err(Error::InvalidParameter {
                op: "IndoorScene::place_meshes",
                name: "diagonal_m",
                value: format!("{diagonal_m:?}"),
                reason: "must be a non-empty range of positive lengths",
            });
        }
        if library.is_empty() {
            return Err(Error::InvalidParameter {
                op: "IndoorScene::place_meshes",
                name: "library",
                value: "empty".into(),
                reason: "needs at least one mesh to place",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let room = self.room_size_m;
        for _ in 0..count {
            let mesh = Arc::clone(&library[rng.random_range(0..library.len())]);
            let (scale, centre) = scale_to_diagonal(
                &mesh,
                rng.random_range(diagonal_m.clone()),
                "IndoorScene::place_meshes",
            )?;
            let rotation = random_rotation(&mut rng);
            let lowest = mesh
                .vertices()
                .map(|p| (rotation * ((p - centre) * scale)).z)
                .fold(f64::INFINITY, f64::min);
            let at = Vector3::new(
                rng.random_range(0.5..room.x - 0.5),
                rng.random_range(0.5..room.y - 0.5),
                -lowest,
            );
            // world = R·(s·(p − c)) + at = R·(s·p) + (at − R·(s·c)).
            let translation = at - rotation * (centre.coords * scale);
            let pose = Isometry3::from_parts(Translation3::from(translation), rotation);
            self.meshes.push(SceneMesh { mesh, scale, pose });
        }
        Ok(())
    }
}

/// What a sensor's rays can hit: a scene in world coordinates, metres.
pub trait Scene: Sync {
    /// Distance along the unit ray `(origin, dir)` to the nearest surface, if any.
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64>;
}

impl Scene for IndoorScene {
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let mut best = room_interior_hit(&self.room_size_m, origin, dir);
        for b in &self.boxes {
            best = nearer(best, box_hit(b, origin, dir));
        }
        for c in &self.cylinders {
            best = nearer(best, cylinder_hit(c, origin, dir));
        }
        for m in &self.meshes {
            best = nearer(best, m.cast(origin, dir));
        }
        best
    }
}

/// One mesh alone in space, its bounding box centred on the world origin: what a turntable
/// scanner sees of an object (no floor, no walls).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectScene {
    /// The object.
    pub object: SceneMesh,
}

impl ObjectScene {
    /// `mesh` turned by `rotation` and scaled so that its bounding box's diagonal is
    /// `diagonal_m`, the box's centre at the origin.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a diagonal that is not positive and finite, or a mesh
    /// whose bounding box has no extent.
    pub fn centred(
        mesh: Arc<MeshBvh>,
        diagonal_m: f64,
        rotation: UnitQuaternion<f64>,
    ) -> Result<Self> {
        if !(diagonal_m.is_finite() && diagonal_m > 0.0) {
            return Err(Error::InvalidParameter {
                op: "ObjectScene::centred",
                name: "diagonal_m",
                value: diagonal_m.to_string(),
                reason: "must be positive and finite",
            });
        }
        let (scale, centre) = scale_to_diagonal(&mesh, diagonal_m, "ObjectScene::centred")?;
        // world = R·(s·(p − c)) = R·(s·p) − R·(s·c).
        let translation = -(rotation * (centre.coords * scale));
        let pose = Isometry3::from_parts(Translation3::from(translation), rotation);
        Ok(Self { object: SceneMesh { mesh, scale, pose } })
    }
}

impl Scene for ObjectScene {
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.object.cast(origin, dir)
    }
}

/// The scale that gives `mesh`'s bounding box a diagonal of `diagonal_m`, and the box's
/// centre in the mesh's frame.
fn scale_to_diagonal(
    mesh: &MeshBvh,
    diagonal_m: f64,
    op: &'static str,
) -> Result<(f64, Point3<f64>)> {
    let (lo, hi) = mesh.bounds();
    let diagonal = (hi - lo).norm();
    if !(diagonal.is_finite() && diagonal > 0.0) {
        return Err(Error::InvalidParameter {
            op,
            name: "mesh",
            value: format!("bounding box {lo:?} – {hi:?}"),
            reason: "a placed mesh needs an extent",
        });
    }
    Ok((diagonal_m / diagonal, Point3::from((lo.coords + hi.coords) / 2.0)))
}

fn nearer(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

const EPS: f64 = 1e-9;

fn room_interior_hit(size: &Vector3<f64>, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    // From inside, the ray leaves through the nearest wall it heads for.
    (0..3)
        .filter_map(|a| {
            if d[a].abs() < EPS {
                None
            } else {
                let wall = if d[a] > 0.0 { size[a] } else { 0.0 };
                Some((wall - o[a]) / d[a])
            }
        })
        .filter(|t| *t > EPS)
        .reduce(f64::min)
}

fn box_hit(b: &SceneBox, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    // Slab test in the box's frame.
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), -b.yaw_rad);
    let lo = r * (o - b.center);
    let ld = r * d;
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        let h = b.half_extents_m[a];
        if ld[a].abs() < EPS {
            if lo[a].abs() > h {
                return None;
            }
        } else {
            let (ta, tb) = ((-h - lo[a]) / ld[a], (h - lo[a]) / ld[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t0 <= t1 && t0 > EPS).then_some(t0)
}

fn cylinder_hit(c: &SceneCylinder, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    let (px, py) = (o.x - c.axis_xy[0], o.y - c.axis_xy[1]);
    let a = d.x * d.x + d.y * d.y;
    let inside_z = |t: f64| {
        let z = o.z + t * d.z;
        z >= c.z_range_m[0] && z <= c.z_range_m[1]
    };
    let mut best = None;
    if a > EPS {
        let b = 2.0 * (px * d.x + py * d.y);
        let cc = px * px + py * py - c.radius_m * c.radius_m;
        let disc = b * b - 4.0 * a * cc;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / (2.0 * a);
            if t > EPS && inside_z(t) {
                best = Some(t);
            }
        }
    }
    // The top cap.
    if d.z.abs() > EPS {
        let t = (c.z_range_m[1] - o.z) / d.z;
        let (x, y) = (px + t * d.x, py + t * d.y);
        if t > EPS && x * x + y * y <= c.radius_m * c.radius_m {
            best = nearer(best, Some(t));
        }
    }
    best
}

/// A pinhole depth camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthCamera {
    /// Image width and height, pixels.
    pub resolution: [u32; 2],
    /// Horizontal field of view, degrees.
    pub horizontal_fov_deg: f64,
    /// Ranges beyond this are not measured, metres.
    pub max_range_m: f64,
    /// Standard deviation of the range noise, metres.
    pub range_noise_m: f64,
}

impl DepthCamera {
    /// A Kinect-like sensor: 320 × 240, 60° field of view, 6 m range, 3 mm noise.
    pub fn kinect_like() -> Self {
        Self {
            resolution: [320, 240],
            horizontal_fov_deg: 60.0,
            max_range_m: 6.0,
            range_noise_m: 0.003,
        }
    }

    /// Scans `scene` from `t_world_from_camera`; points are returned in the camera frame.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a zero resolution or a field of view outside (0, 180);
    /// [`Error::TooFewPoints`] if nothing is in view.
    pub fn scan(
        &self,
        scene: &impl Scene,
        t_world_from_camera: &Isometry3<f64>,
        seed: u64,
    ) -> Result<PointCloud> {
        let [w, h] = self.resolution;
        if w == 0 || h == 0 || !(self.horizontal_fov_deg > 0.0 && self.horizontal_fov_deg < 180.0) {
            return Err(Error::InvalidParameter {
                op: "DepthCamera::scan",
                name: "resolution / horizontal_fov_deg",
                value: format!("{w}x{h} / {}", self.horizontal_fov_deg),
                reason: "resolution must be positive and the field of view within (0, 180)",
            });
        }
        let f = f64::from(w) / 2.0 / (self.horizontal_fov_deg.to_radians() / 2.0).tan();
        let (cx, cy) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
        let pixel_ray = |u: u32, v: u32| {
            Vector3::new((f64::from(u) + 0.5 - cx) / f, (f64::from(v) + 0.5 - cy) / f, 1.0)
                .normalize()
        };
        let rays = SensorRays { rows: h, columns: w, direction: &pixel_ray };
        rays.scan(scene, t_world_from_camera, self.max_range_m, self.range_noise_m, seed)
    }
}

/// A spinning multi-beam laser scanner (a Velodyne-like LiDAR): `rings` beams at elevations
/// evenly spread over `elevation_deg`, each sampled at `azimuth_steps` angles of a full turn.
/// Sensor frame: x forward, y left, z up (the spin axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserScanner {
    /// Beams.
    pub rings: u32,
    /// Lowest and highest beam elevation, degrees.
    pub elevation_deg: [f64; 2],
    /// Samples per turn.
    pub azimuth_steps: u32,
    /// Ranges beyond this are not measured, metres.
    pub max_range_m: f64,
    /// Standard deviation of the range noise, metres.
    pub range_noise_m: f64,
}

impl LaserScanner {
    /// A VLP-16-like sensor: 16 beams over ±15°, 0.2° azimuth steps, 100 m range, 1 cm noise.
    pub fn vlp16_like() -> Self {
        Self {
            rings: 16,
            elevation_deg: [-15.0, 15.0],
            azimuth_steps: 1800,
            max_range_m: 100.0,
            range_noise_m: 0.01,
        }
    }

    /// Scans `scene` from `t_world_from_sensor`; points are returned in the sensor frame.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for no ring or azimuth step, or elevations outside
    /// (−90°, 90°) or decreasing; [`Error::TooFewPoints`] if nothing is in range.
    pub fn scan(
        &self,
        scene: &impl Scene,
        t_world_from_sensor: &Isometry3<f64>,
        seed: u64,
    ) -> Result<PointCloud> {
        let [lo, hi] = self.elevation_deg;
        if self.rings == 0 || self.azimuth_steps == 0 || !(lo > -90.0 && lo <= hi && hi < 90.0) {
            return Err(Error::InvalidParameter {
                op: "LaserScanner::scan",
                name: "rings / azimuth_steps / elevation_deg",
                value: format!("{} / {} / {lo}..{hi}", self.rings, self.azimuth_steps),
                reason: "needs a ring, an azimuth step and elevations within (-90, 90), lowest first",
            });
        }
        let step_deg = if self.rings > 1 { (hi - lo) / f64::from(self.rings - 1) } else { 0.0 };
        let beam_ray = |azimuth: u32, ring: u32| {
            let elevation = (lo + step_deg * f64::from(ring)).to_radians();
            let yaw = std::f64::consts::TAU * f64::from(azimuth) / f64::from(self.azimuth_steps);
            Vector3::new(elevation.cos() * yaw.cos(), elevation.cos() * yaw.sin(), elevation.sin())
        };
        let rays =
            SensorRays { rows: self.rings, columns: self.azimuth_steps, direction: &beam_ray };
        rays.scan(scene, t_world_from_sensor, self.max_range_m, self.range_noise_m, seed)
    }
}

/// A sensor's rays: `rows × columns` unit directions in the sensor frame.
struct SensorRays<'a> {
    rows: u32,
    columns: u32,
    direction: &'a (dyn Fn(u32, u32) -> Vector3<f64> + Sync),
}

impl SensorRays<'_> {
    /// The nearest hit of every ray within `max_range_m`, with Gaussian range noise (one
    /// seeded stream per row, so the result does not depend on the thread count), in the
    /// sensor frame.
    fn scan(
        &self,
        scene: &impl Scene,
        t_world_from_sensor: &Isometry3<f64>,
        max_range_m: f64,
        range_noise_m: f64,
        seed: u64,
    ) -> Result<PointCloud> {
        let origin = Point3::from(t_world_from_sensor.translation.vector);
        let points: Vec<Point3<f32>> = (0..self.rows)
            .into_par_iter()
            .flat_map_iter(|row| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (u64::from(row) << 32));
                (0..self.columns)
                    .filter_map(|column| {
                        let ray = (self.direction)(column, row);
                        let t = scene.cast(&origin, &(t_world_from_sensor.rotation * ray))?;
                        if t > max_range_m {
                            return None;
                        }
                        let noisy = t + range_noise_m * standard_normal(&mut rng);
                        Some((ray * noisy).cast::<f32>().into())
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        if points.is_empty() {
            return Err(Error::TooFewPoints { op: "sensor scan", needed: 1, got: 0 });
        }
        Ok(PointCloud::new(points))
    }
}

/// A standard normal sample (Box–Muller).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The camera pose at `eye` looking at `target`, with the image's y axis pointing down
/// (world z up).
pub fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).try_normalize(1e-9).unwrap_or_else(Vector3::x);
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(Translation3::from(eye.coords), UnitQuaternion::from_rotation_matrix(&r))
}

/// `views` scans of `scene` by `camera` as a turntable scanner takes them: viewpoint `k` at
/// `distance_m` from the origin and `elevation_deg` above the horizontal plane, turned
/// `k · step_deg` about the vertical (z) axis, looking at the origin. Each scan is in its
/// camera frame, with the camera's pose in the world (`world = pose · scan`); scan `k` gets
/// the noise seed `seed + k`.
///
/// # Errors
/// [`Error::InvalidParameter`] for no view, a distance that is not positive and finite, or
/// an elevation outside (−90°, 90°); the camera's errors (a view that sees nothing).
pub fn turntable_scans(
    scene: &impl Scene,
    camera: &DepthCamera,
    views: usize,
    distance_m: f64,
    elevation_deg: f64,
    step_deg: f64,
    seed: u64,
) -> Result<Vec<(PointCloud, Isometry3<f64>)>> {
    let geometry_ok = views > 0
        && distance_m.is_finite()
        && distance_m > 0.0
        && elevation_deg.abs() < 90.0
        && step_deg.is_finite();
    if !geometry_ok {
        return Err(Error::InvalidParameter {
            op: "turntable_scans",
            name: "views / distance_m / elevation_deg / step_deg",
            value: format!("{views} / {distance_m} / {elevation_deg} / {step_deg}"),
            reason: "needs a view, a positive distance, an elevation within (-90, 90) and a finite step",
        });
    }
    let elevation = elevation_deg.to_radians();
    (0..views)
        .map(|k| {
            let azimuth = (k as f64 * step_deg).to_radians();
            let eye = Point3::new(
                distance_m * elevation.cos() * azimuth.cos(),
                distance_m * elevation.cos() * azimuth.sin(),
                distance_m * elevation.sin(),
            );
            let pose = look_at(eye, Point3::origin());
            Ok((camera.scan(scene, &pose, seed.wrapping_add(k as u64))?, pose))
        })
        .collect()
}

/// A uniformly random rotation (Shoemake's method) from `rng`.
pub fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

/// A registration problem made by scanning one scene from two poses.
#[derive(Debug, Clone)]
pub struct ScanPair {
    /// The first scan, in its (rotated) sensor frame.
    pub src: PointCloud,
    /// The second scan, in its sensor frame.
    pub tgt: PointCloud,
    /// The exact transform from the source frame to the target frame.
    pub t_tgt_from_src: Isometry3<f64>,
}

/// Two overlapping scans of [`IndoorScene::random`]`(seed)` from nearby viewpoints looking at
/// the same corner, the source additionally rotated by a random rotation of at least 90°, as
/// the `demo` registers.
///
/// # Errors
/// If a scan sees nothing (cannot happen for the scenes [`IndoorScene::random`] makes).
pub fn demo_pair(seed: u64) -> Result<ScanPair> {
    let scene = IndoorScene::random(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let room = scene.room_size_m;
    let target = Point3::new(room.x * 0.5, room.y * 0.5, 0.8);
    let eye_a = Point3::new(room.x * 0.15, room.y * 0.2, 1.6);
    let eye_b = Point3::new(room.x * 0.35, room.y * 0.12, 1.4);
    let t_world_from_a = look_at(eye_a, target);
    let t_world_from_b = look_at(eye_b, target + Vector3::new(0.6, 0.4, 0.0));
    let camera = DepthCamera::kinect_like();
    let scan_a = camera.scan(&scene, &t_world_from_a, seed ^ 0xa)?;
    let tgt = camera.scan(&scene, &t_world_from_b, seed ^ 0xb)?;
    let spin = loop {
        let q = random_rotation(&mut rng);
        if q.angle() >= std::f64::consts::FRAC_PI_2 {
            break q;
        }
    };
    let t_src_from_a = Isometry3::from_parts(Translation3::identity(), spin);
    let src = scan_a.transformed(&t_src_from_a);
    let t_tgt_from_src = t_world_from_b.inverse() * t_world_from_a * t_src_from_a.inverse();
    Ok(ScanPair { src, tgt, t_tgt_from_src })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::KdTree3;

    #[test]
    fn scans_lie_on_the_scene_and_overlap() {
        let pair = demo_pair(7).unwrap();
        assert!(pair.src.len() > 40_000 && pair.tgt.len() > 40_000);
        // Under the true pose, most source points have a target point within 3 cm.
        let moved = pair.src.transformed(&pair.t_tgt_from_src);
        let tree = KdTree3::new(pair.tgt.positions()).unwrap();
        let close =
            moved.positions().iter().filter(|p| tree.nearest(p).distance_sq < 0.03 * 0.03).count();
        let overlap = close as f64 / moved.len() as f64;
        assert!(overlap > 0.3 && overlap < 0.95, "overlap {overlap}");
        // The extra spin makes the identity a bad guess.
        let a = pair.t_tgt_from_src.rotation.angle().to_degrees();
        assert!(a > 30.0, "relative rotation {a}°");
    }

    #[test]
    fn ray_hits_the_right_surface() {
        let scene = IndoorScene {
            room_size_m: Vector3::new(4.0, 4.0, 3.0),
            boxes: vec![],
            cylinders: vec![],
            meshes: vec![],
        };
        let t = scene.cast(&Point3::new(1.0, 2.0, 1.0), &-Vector3::z()).unwrap();
        assert!((t - 1.0).abs() < 1e-12);
        let with_box = IndoorScene {
            boxes: vec![SceneBox {
                center: Point3::new(3.0, 2.0, 0.5),
                half_extents_m: Vector3::new(0.5, 0.5, 0.5),
                yaw_rad: 0.0,
            }],
            ..scene
        };
        let t = with_box.cast(&Point3::new(1.0, 2.0, 0.5), &Vector3::x()).unwrap();
        assert!((t - 1.5).abs() < 1e-12);
    }

    fn cube_mesh() -> Arc<MeshBvh> {
        Arc::new(MeshBvh::unit_cube())
    }

    #[test]
    fn placed_meshes_stand_on_the_floor_and_are_seen() {
        let mut scene = IndoorScene::random(4);
        scene.boxes.clear();
        scene.cylinders.clear();
        scene.place_meshes(&[cube_mesh()], 3, 0.3..1.2, 9).unwrap();
        assert_eq!(scene.meshes.len(), 3);
        for m in &scene.meshes {
            let corners: Vec<Point3<f64>> = (0..8)
                .map(|i| {
                    let c =
                        Point3::new(f64::from(i & 1), f64::from((i >> 1) & 1), f64::from(i >> 2));
                    m.pose * (c * m.scale)
                })
                .collect();
            // The box of the turned cube's corners rests on z = 0 (its lowest corner).
            let lowest = corners.iter().map(|c| c.z).fold(f64::INFINITY, f64::min);
            assert!(lowest.abs() < 1e-9, "lowest corner at {lowest}");
            let diagonal = 3f64.sqrt() * m.scale;
            assert!((0.3..1.2).contains(&diagonal), "{diagonal}");
            // A ray cast down onto the placed cube's centre hits its top surface.
            let centre = m.pose * (Point3::new(0.5, 0.5, 0.5) * m.scale);
            let from = Point3::new(centre.x, centre.y, 2.5);
            let t = scene.cast(&from, &-Vector3::z()).unwrap();
            assert!(2.5 - t > centre.z, "hit at height {} below the centre {}", 2.5 - t, centre.z);
        }
        let mut again = IndoorScene::random(4);
        again.boxes.clear();
        again.cylinders.clear();
        again.place_meshes(&[cube_mesh()], 3, 0.3..1.2, 9).unwrap();
        assert_eq!(again, scene);
        assert!(scene.place_meshes(&[], 1, 0.3..1.2, 0).is_err());
        assert!(scene.place_meshes(&[cube_mesh()], 1, 1.2..0.3, 0).is_err());
    }

    #[test]
    fn the_laser_scans_rings_all_round() {
        let scene = IndoorScene::random(2);
        let laser = LaserScanner { azimuth_steps: 360, ..LaserScanner::vlp16_like() };
        let centre = scene.room_size_m / 2.0;
        let pose = Isometry3::translation(centre.x, centre.y, 1.2);
        let cloud = laser.scan(&scene, &pose, 5).unwrap();
        // Inside a closed room every beam hits something.
        assert_eq!(cloud.len(), 16 * 360);
        // Each point's elevation is one of the 16 beams' (up to the range noise).
        let ring_step = 30.0 / 15.0;
        for p in cloud.positions().iter().step_by(37) {
            let elevation = (p.z / p.coords.norm()).asin().to_degrees() + 15.0;
            let off = (elevation / ring_step - (elevation / ring_step).round()).abs() * ring_step;
            assert!(off < 0.3, "{p:?} is {off}° off its ring");
        }
        assert_eq!(laser.scan(&scene, &pose, 5).unwrap(), cloud);
        let bad = LaserScanner { elevation_deg: [10.0, -10.0], ..laser };
        assert!(bad.scan(&scene, &pose, 5).is_err());
    }

    #[test]
    fn an_object_scene_is_the_centred_mesh_alone() {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
        let scene = ObjectScene::centred(cube_mesh(), 2.0, turn).unwrap();
        let side = 2.0 / 3f64.sqrt();
        // Straight down onto the centre: the top face, half a side above the origin.
        let t = scene.cast(&Point3::new(0.0, 0.0, 5.0), &-Vector3::z()).unwrap();
        assert!((t - (5.0 - side / 2.0)).abs() < 1e-9, "{t}");
        // Nothing else is there: a ray that misses the cube hits nothing.
        assert!(scene.cast(&Point3::new(3.0, 0.0, 5.0), &-Vector3::z()).is_none());
        assert!(ObjectScene::centred(cube_mesh(), 0.0, turn).is_err());
        assert!(ObjectScene::centred(cube_mesh(), f64::NAN, turn).is_err());
    }

    #[test]
    fn turntable_scans_see_the_object_from_turning_viewpoints() {
        let scene = ObjectScene::centred(cube_mesh(), 1.0, UnitQuaternion::identity()).unwrap();
        let camera = DepthCamera { resolution: [80, 60], ..DepthCamera::kinect_like() };
        let scans = turntable_scans(&scene, &camera, 3, 2.0, 20.0, 45.0, 7).unwrap();
        assert_eq!(scans.len(), 3);
        let half_side = 0.5 / 3f64.sqrt();
        for (k, (scan, pose)) in scans.iter().enumerate() {
            // In the world every point lies on the cube (up to the 3 mm range noise).
            for p in scan.positions() {
                let w = pose * p.cast::<f64>();
                let inf_norm = w.coords.abs().max();
                assert!((inf_norm - half_side).abs() < 0.02, "{w:?} off the cube");
            }
            let azimuth = pose.translation.vector.y.atan2(pose.translation.vector.x);
            let expected = (45.0 * k as f64).to_radians();
            assert!((azimuth - expected).abs() < 1e-9, "view {k} at {azimuth} rad");
            assert!((pose.translation.vector.norm() - 2.0).abs() < 1e-9);
        }
        assert_ne!(scans[0].0, scans[1].0);
        let again = turntable_scans(&scene, &camera, 3, 2.0, 20.0, 45.0, 7).unwrap();
        assert_eq!(again[2].0, scans[2].0);
        assert!(turntable_scans(&scene, &camera, 0, 2.0, 20.0, 45.0, 7).is_err());
        assert!(turntable_scans(&scene, &camera, 1, 2.0, 90.0, 45.0, 7).is_err());
        assert!(turntable_scans(&scene, &camera, 1, -1.0, 0.0, 45.0, 7).is_err());
    }

    #[test]
    fn seeded_and_rejects_bad_camera() {
        let a = demo_pair(3).unwrap();
        let b = demo_pair(3).unwrap();
        assert_eq!(a.src, b.src);
        let bad = DepthCamera { resolution: [0, 10], ..DepthCamera::kinect_like() };
        assert!(bad.scan(&IndoorScene::random(1), &Isometry3::identity(), 0).is_err());
    }
}
