//! Supervised pairs from simulated scans (issue #20): two views of a procedural room —
//! optionally furnished with mesh objects — or of one object alone, by the simulated depth
//! camera or laser scanner
//! (`msreg_geometry::synthetic`), from viewpoints drawn per pair, so
//! that the pairs hold what UDGE crops of one scan do not — two sensors' sampling of one
//! surface, partial views, occlusion, density falling with range and incidence, range
//! noise — with positives exact under the known relative pose.
//!
//! Pair `index` is always room `scene_seed + index`; its viewpoints, sensor noise and
//! augmentation come from the pair's seed, so each epoch sees the room from new places.

use std::sync::Arc;

use msreg_geometry::ports::{PairSource, TrainingPair};
use msreg_geometry::raycast::MeshBvh;
use msreg_geometry::synthetic::{
    DepthCamera, IndoorScene, LaserScanner, ObjectScene, ScanPair, Scene, look_at, random_rotation,
};
use msreg_geometry::{Correspondence, PointCloud};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use rand_chacha::ChaCha8Rng;

use super::supervised::{aligned_positives, augment_posed_pair};
use super::{SupervisedConfig, check_index, pair_rng};
use crate::error::{Error, Result, invalid};
use crate::tracked::TrackedCloud;
use crate::transforms::{Compose, GridSampling, Transform as _};

/// What [`SimulatedScans`] scans and from where.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedOptions {
    /// Distinct rooms (the source's length).
    pub scenes: usize,
    /// Room `i` is `IndoorScene::random(scene_seed + i)`, with its objects placed from the
    /// same seed.
    pub scene_seed: u64,
    /// The sensor of both views of a camera pair.
    pub camera: DepthCamera,
    /// The sensor of both views of a laser pair, mounted level at the camera's viewpoint
    /// and facing where the camera would look.
    pub laser: LaserScanner,
    /// The fraction of pairs (drawn per pair) seen by the laser instead of the camera; 0
    /// draws nothing, so the camera pairs are those of a source without a laser.
    pub laser_fraction: f64,
    /// Objects to furnish the rooms with (`IndoorScene::place_meshes`), e.g. the meshes of
    /// `../shared/data/meshes`; none keeps the procedural furniture only.
    pub meshes: Vec<Arc<MeshBvh>>,
    /// Objects per room, when `meshes` is not empty.
    pub meshes_per_room: usize,
    /// Range of the objects' sizes (bounding-box diagonal), metres. Up to a few metres: the
    /// network sees sizes in grid cells, so a 2 m object at a 4 cm grid is what a 10 cm
    /// object is at a 2 mm grid (the bunny's).
    pub mesh_diagonal_m: [f64; 2],
    /// The fraction of pairs (drawn per pair) that see one of `meshes` alone
    /// ([`ObjectScene`]) from two viewpoints around it, as a turntable scanner does, instead
    /// of a room; 0 draws nothing, so the room pairs are those of a source without objects.
    /// Object pairs are camera pairs.
    pub object_fraction: f64,
    /// Range of an object pair's object size (bounding-box diagonal), metres: sized in grid
    /// cells as a scanned object is at its own grid (the bunny, 0.25 m across, is 125 cells
    /// of its 2 mm grid; 3 m is 120 cells of a 2.5 cm grid).
    pub object_diagonal_m: [f64; 2],
    /// Largest turn about the object between the two viewpoints of an object pair, degrees.
    pub max_object_turn_deg: f64,
    /// Largest distance between the two viewpoints, metres.
    pub max_baseline_m: f64,
    /// Views drawn per pair before a pair that overlaps too little is an error.
    pub max_attempts: usize,
    /// Depth frames fused into each camera view (1: a single frame). A 3DMatch fragment
    /// fuses 50 frames of a moving hand-held camera in its first camera's frame, so parts
    /// of it were seen from elsewhere than its origin: what free-space reasoning about a
    /// fragment must tolerate.
    pub frames_per_view: usize,
    /// With several frames per view, the path the camera moves along from the first frame
    /// to the last, metres (sideways and vertically, turning 15° per metre about the
    /// camera's y axis).
    pub frame_path_m: f64,
}

impl SimulatedOptions {
    /// `scenes` rooms seen by a Kinect-like camera from viewpoints up to 1.5 m apart.
    pub fn kinect(scenes: usize, scene_seed: u64) -> Self {
        Self {
            scenes,
            scene_seed,
            camera: DepthCamera::kinect_like(),
            laser: LaserScanner::vlp16_like(),
            laser_fraction: 0.0,
            meshes: Vec::new(),
            meshes_per_room: 4,
            mesh_diagonal_m: [0.4, 2.5],
            object_fraction: 0.0,
            object_diagonal_m: [1.5, 3.2],
            max_object_turn_deg: 90.0,
            max_baseline_m: 1.5,
            max_attempts: 20,
            frames_per_view: 1,
            frame_path_m: 0.5,
        }
    }
}

/// Reads mesh files (OFF, OBJ, PLY, optionally `.gz`) and prepares each for ray casting, for
/// [`SimulatedOptions::meshes`].
///
/// # Errors
/// [`Error::File`] for a file that cannot be read as a mesh, [`Error::Geometry`] for a
/// mesh without triangles.
pub fn load_meshes(paths: &[std::path::PathBuf]) -> Result<Vec<Arc<MeshBvh>>> {
    paths
        .iter()
        .map(|path| {
            let mesh = msreg_io::read_mesh(path)?;
            let vertices: Vec<Point3<f64>> = mesh.vertices().iter().map(|v| v.cast()).collect();
            Ok(Arc::new(MeshBvh::new(&vertices, mesh.triangles())?))
        })
        .collect()
}

/// Salt of the seed that places a room's objects, so that they do not repeat its furniture.
const MESH_PLACEMENT_SALT: u64 = 0x6d65_7368;

/// Salt of the seed that picks, sizes and turns an object pair's object.
const OBJECT_SALT: u64 = 0x6f62_6a65;

/// Pairs of simulated depth scans with exact positives, behind [`PairSource`].
#[derive(Debug)]
pub struct SimulatedScans {
    config: SupervisedConfig,
    options: SimulatedOptions,
    pre_grid: Option<GridSampling>,
    augment: Compose,
}

impl SimulatedScans {
    /// A source of `options.scenes` rooms, pairs made as `config` says (pre-grid, positive
    /// distance, minimum overlap, positives kept, augmentation: the schema of
    /// `configs/udge/3dmatch-supervised.toml`).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a bad configuration, no scene, a non-positive baseline or
    /// no attempt.
    pub fn new(config: SupervisedConfig, options: SimulatedOptions) -> Result<Self> {
        let (pre_grid, augment) = config.build()?;
        if options.scenes == 0 {
            return Err(invalid("scenes", 0, "must be at least 1"));
        }
        if !(options.max_baseline_m.is_finite() && options.max_baseline_m > 0.0) {
            return Err(invalid("max_baseline_m", options.max_baseline_m, "must be positive"));
        }
        if options.frames_per_view == 0 {
            return Err(invalid("frames_per_view", 0, "must be at least 1"));
        }
        if !(options.frame_path_m.is_finite() && options.frame_path_m >= 0.0) {
            return Err(invalid(
                "frame_path_m",
                options.frame_path_m,
                "must be finite, not negative",
            ));
        }
        if options.max_attempts == 0 {
            return Err(invalid("max_attempts", 0, "must be at least 1"));
        }
        if !(0.0..=1.0).contains(&options.laser_fraction) {
            return Err(invalid("laser_fraction", options.laser_fraction, "must be in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&options.object_fraction) {
            return Err(invalid("object_fraction", options.object_fraction, "must be in [0, 1]"));
        }
        if options.object_fraction > 0.0 {
            if options.meshes.is_empty() {
                return Err(invalid("object_fraction", options.object_fraction, "needs meshes"));
            }
            let [lo, hi] = options.object_diagonal_m;
            if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
                return Err(invalid(
                    "object_diagonal_m",
                    format!("{lo}..{hi}"),
                    "must be positive lengths, the smaller first",
                ));
            }
            let turn = options.max_object_turn_deg;
            if !(turn > 0.0 && turn <= 180.0) {
                return Err(invalid("max_object_turn_deg", turn, "must be in (0, 180]"));
            }
        }
        Ok(Self { config, options, pre_grid, augment })
    }

    /// Two viewpoints of `scene` looking at one focus: the first anywhere in the room's
    /// middle at standing height, the second within the baseline of it, each looking at the
    /// focus moved by up to 0.4 m.
    fn views(&self, scene: &IndoorScene, rng: &mut ChaCha8Rng) -> (Isometry3<f64>, Isometry3<f64>) {
        let room = scene.room_size_m;
        let inside = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
            Point3::new(
                rng.random_range(lo * room.x..hi * room.x),
                rng.random_range(lo * room.y..hi * room.y),
                rng.random_range(1.0..2.0),
            )
        };
        let focus = Point3::new(
            rng.random_range(0.3 * room.x..0.7 * room.x),
            rng.random_range(0.3 * room.y..0.7 * room.y),
            rng.random_range(0.3..1.2),
        );
        let eye_a = inside(rng, 0.1, 0.9);
        let step = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
        let step = step.try_normalize(1e-9).unwrap_or_else(Vector3::x)
            * rng.random_range(0.0..self.options.max_baseline_m);
        let eye_b = Point3::new(
            (eye_a.x + step.x).clamp(0.1 * room.x, 0.9 * room.x),
            (eye_a.y + step.y).clamp(0.1 * room.y, 0.9 * room.y),
            rng.random_range(1.0..2.0),
        );
        let jitter = |rng: &mut ChaCha8Rng| {
            focus + Vector3::new(rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4), 0.0)
        };
        let target_a = jitter(rng);
        let target_b = jitter(rng);
        (look_at(eye_a, target_a), look_at(eye_b, target_b))
    }

    /// Two viewpoints of an object of diagonal `diagonal_m` centred on the origin: the first
    /// at any azimuth, both 1.1–1.4 diagonals away, 20° below to 45° above its middle, the
    /// second turned up to the largest turn about the vertical axis, each looking at a point
    /// within a tenth of the diagonal of the centre.
    fn object_views(
        &self,
        diagonal_m: f64,
        rng: &mut ChaCha8Rng,
    ) -> (Isometry3<f64>, Isometry3<f64>) {
        let max_turn = self.options.max_object_turn_deg.to_radians();
        let azimuth_a = rng.random_range(0.0..std::f64::consts::TAU);
        let azimuth_b = azimuth_a + rng.random_range(-max_turn..=max_turn);
        let view = |rng: &mut ChaCha8Rng, azimuth: f64| {
            let distance = diagonal_m * rng.random_range(1.1..1.4);
            let elevation = rng.random_range(-20f64..45.0).to_radians();
            let eye = Point3::new(
                distance * elevation.cos() * azimuth.cos(),
                distance * elevation.cos() * azimuth.sin(),
                distance * elevation.sin(),
            );
            let aim = Vector3::from_fn(|_, _| rng.random_range(-0.1..0.1) * diagonal_m);
            look_at(eye, Point3::from(aim))
        };
        let a = view(rng, azimuth_a);
        (a, view(rng, azimuth_b))
    }

    /// The object of an object pair, its mesh, size and turn drawn from `object_seed`, and
    /// its diagonal, metres.
    fn object_scene(&self, object_seed: u64) -> Result<(ObjectScene, f64)> {
        use rand::SeedableRng as _;
        let mut rng = ChaCha8Rng::seed_from_u64(object_seed);
        let meshes = &self.options.meshes;
        let mesh = Arc::clone(&meshes[rng.random_range(0..meshes.len())]);
        let [lo, hi] = self.options.object_diagonal_m;
        let diagonal_m = if lo < hi { rng.random_range(lo..hi) } else { lo };
        Ok((ObjectScene::centred(mesh, diagonal_m, random_rotation(&mut rng))?, diagonal_m))
    }

    /// Pair `index` under `seed`: the two scans (source = the first view) after the pre-grid
    /// and the augmentation, and their positives.
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`]; [`Error::InsufficientOverlap`] when no drawn pair of views
    /// overlaps more than the configuration's minimum; scan and transform errors.
    pub fn sample(&self, index: usize, seed: u64) -> Result<TrainingPair> {
        let Drawn { src, tgt, positives, t_tgt_from_src, mut rng } =
            self.draw(index, seed, self.pre_grid.as_ref())?;
        let (augment, max_pairs) = (&self.augment, self.config.max_pairs);
        let (pair, _, _) = augment_posed_pair(
            src,
            tgt,
            &positives,
            &t_tgt_from_src,
            augment,
            max_pairs,
            &mut rng,
        )?;
        Ok(pair)
    }

    /// Pair `index` under `seed` as the sensors took it: the scene and the sequence of drawn
    /// viewpoints and sensor noise of [`SimulatedScans::sample`], each scan in its sensor
    /// frame with neither the pre-grid nor the augmentation, and the exact `t_tgt_from_src` —
    /// a posed pair of distinct scans for evaluation (`simulate-rooms`). The overlap rule is
    /// the configuration's, measured on the raw scans, so the views accepted can be a later
    /// (or earlier) draw than the ones `sample` accepts.
    ///
    /// # Errors
    /// As [`SimulatedScans::sample`].
    pub fn scans(&self, index: usize, seed: u64) -> Result<ScanPair> {
        let Drawn { src, tgt, t_tgt_from_src, .. } = self.draw(index, seed, None)?;
        Ok(ScanPair { src: src.into_parts().0, tgt: tgt.into_parts().0, t_tgt_from_src })
    }

    /// The scene of pair `index` (an object alone or a furnished room, by the pair's draw)
    /// scanned from views drawn until they overlap enough (see [`SimulatedScans::scan_pair`]).
    fn draw(&self, index: usize, seed: u64, grid: Option<&GridSampling>) -> Result<Drawn> {
        check_index(index, self.options.scenes)?;
        let room_seed = self.options.scene_seed.wrapping_add(index as u64);
        let mut rng = pair_rng(seed, index);
        let by_laser =
            self.options.laser_fraction > 0.0 && rng.random_bool(self.options.laser_fraction);
        let by_object =
            self.options.object_fraction > 0.0 && rng.random_bool(self.options.object_fraction);
        if by_object {
            let (object, diagonal_m) = self.object_scene(room_seed ^ OBJECT_SALT)?;
            let name = format!("simulated object {index}");
            let views = |r: &mut ChaCha8Rng| self.object_views(diagonal_m, r);
            return self.scan_pair(&object, &name, false, grid, rng, views);
        }
        let mut scene = IndoorScene::random(room_seed);
        if !self.options.meshes.is_empty() {
            let placement = room_seed ^ MESH_PLACEMENT_SALT;
            let [lo, hi] = self.options.mesh_diagonal_m;
            let count = self.options.meshes_per_room;
            scene.place_meshes(&self.options.meshes, count, lo..hi, placement)?;
        }
        let views = |r: &mut ChaCha8Rng| {
            let (a, b) = self.views(&scene, r);
            if by_laser { (level(&a), level(&b)) } else { (a, b) }
        };
        let name = format!("simulated room {index}");
        self.scan_pair(&scene, &name, by_laser, grid, rng, views)
    }

    /// Two scans of `scene` from the views `draw_views` makes, each through `grid` when
    /// given, drawn again (up to the attempts allowed) until they overlap more than the
    /// configuration's minimum.
    fn scan_pair(
        &self,
        scene: &impl Scene,
        name: &str,
        by_laser: bool,
        grid: Option<&GridSampling>,
        mut rng: ChaCha8Rng,
        mut draw_views: impl FnMut(&mut ChaCha8Rng) -> (Isometry3<f64>, Isometry3<f64>),
    ) -> Result<Drawn> {
        let mut best_overlap = 0.0f64;
        for _ in 0..self.options.max_attempts {
            let (t_world_from_a, t_world_from_b) = draw_views(&mut rng);
            let noise_seed: u64 = rng.random();
            let scan = |t: &Isometry3<f64>, salt: u64| -> Result<TrackedCloud> {
                let cloud = if by_laser {
                    self.options.laser.scan(scene, t, noise_seed ^ salt)?
                } else {
                    self.fused_camera_scan(scene, t, noise_seed ^ salt)?
                };
                let cloud = TrackedCloud::new(cloud)?;
                let gridded = match grid {
                    Some(g) => g.apply(cloud, &mut rng_for_grid())?,
                    None => cloud,
                };
                TrackedCloud::new(gridded.into_parts().0)
            };
            let (src, tgt) = match (scan(&t_world_from_a, 0xa), scan(&t_world_from_b, 0xb)) {
                (Ok(s), Ok(t)) => (s, t),
                // A view into a wall from too close sees nothing in range: draw again.
                _ => continue,
            };
            let t_tgt_from_src = t_world_from_b.inverse() * t_world_from_a;
            let positives = aligned_positives(
                src.cloud(),
                tgt.cloud(),
                &t_tgt_from_src,
                self.config.max_dist_overlap_m,
            )?;
            let overlap = positives.len() as f64 / src.len() as f64;
            best_overlap = best_overlap.max(overlap);
            if overlap <= self.config.min_overlap_ratio {
                continue;
            }
            return Ok(Drawn { src, tgt, positives, t_tgt_from_src, rng });
        }
        Err(Error::InsufficientOverlap {
            pair: name.to_string(),
            overlap: best_overlap,
            min: self.config.min_overlap_ratio,
        })
    }
}

impl SimulatedScans {
    /// The camera's view from `t_world_from_camera`, in that camera's frame: one frame, or
    /// [`SimulatedOptions::frames_per_view`] frames along the camera's path fused (each in
    /// view of the first frame's pose, a frame that sees nothing skipped).
    fn fused_camera_scan(
        &self,
        scene: &impl Scene,
        t_world_from_camera: &Isometry3<f64>,
        noise_seed: u64,
    ) -> msreg_geometry::Result<PointCloud> {
        let frames = self.options.frames_per_view;
        let first = self.options.camera.scan(scene, t_world_from_camera, noise_seed)?;
        if frames == 1 {
            return Ok(first);
        }
        let mut positions = first.positions().to_vec();
        for k in 1..frames {
            let along_m = self.options.frame_path_m * k as f64 / (frames - 1) as f64;
            // Sideways and vertically at 2 : 1 (a hand-held sweep), turning as it goes.
            let step = Vector3::new(2.0, 1.0, 0.0).normalize() * along_m;
            let turn =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (15f64 * along_m).to_radians());
            let t_first_from_frame = Isometry3::from_parts(step.into(), turn);
            let t_world_from_frame = t_world_from_camera * t_first_from_frame;
            // A frame that sees nothing in range adds nothing. The frame index goes in the
            // high bits: the two views' seeds differ in the low ones.
            if let Ok(frame) = self.options.camera.scan(
                scene,
                &t_world_from_frame,
                noise_seed ^ ((k as u64) << 32),
            ) {
                positions.extend(frame.transformed(&t_first_from_frame).positions());
            }
        }
        Ok(PointCloud::new(positions))
    }
}

/// Two scans that overlap enough, as [`SimulatedScans::scan_pair`] drew them.
struct Drawn {
    src: TrackedCloud,
    tgt: TrackedCloud,
    /// Source points' nearest target points under the pose, within the positive distance.
    positives: Vec<Correspondence>,
    t_tgt_from_src: Isometry3<f64>,
    /// The pair's RNG after the draw, for the augmentation that follows.
    rng: ChaCha8Rng,
}

/// The laser's pose at a camera's viewpoint: level (spin axis vertical), x along the
/// camera's heading.
fn level(t_world_from_camera: &Isometry3<f64>) -> Isometry3<f64> {
    let forward = t_world_from_camera.rotation * Vector3::z();
    let yaw = forward.y.atan2(forward.x);
    Isometry3::from_parts(
        Translation3::from(t_world_from_camera.translation.vector),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// The pre-grid's RNG: mean mode draws nothing, and a fixed stream keeps the grid
/// independent of the pair's seed.
fn rng_for_grid() -> ChaCha8Rng {
    use rand::SeedableRng as _;
    ChaCha8Rng::seed_from_u64(0)
}

impl PairSource for SimulatedScans {
    type Error = Error;

    fn len(&self) -> usize {
        self.options.scenes
    }

    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair> {
        self.sample(index, seed)
    }
}

#[cfg(test)]
mod tests {
    use msreg_geometry::neighbors::KdTree3;

    use super::*;

    /// The supervised preset's pair rules with a rigid augmentation only, so that the pair's
    /// pose survives and the positives can be checked against it.
    fn rigid_config() -> SupervisedConfig {
        let mut config = SupervisedConfig::three_dmatch().unwrap();
        config.augment = vec![crate::presets::TransformSpec::RandomRotation {
            max_angle_deg: [180.0, 180.0, 180.0],
        }];
        config
    }

    fn small_camera(scenes: usize) -> SimulatedOptions {
        let mut options = SimulatedOptions::kinect(scenes, 11);
        options.camera.resolution = [160, 120];
        options
    }

    #[test]
    fn positives_are_exact_under_the_known_pose() {
        let source = SimulatedScans::new(rigid_config(), small_camera(3)).unwrap();
        assert_eq!(source.len(), 3);
        for index in 0..3 {
            let pair = source.pair(index, 5).unwrap();
            let t = pair.t_tgt_from_src.unwrap(); // a rigid augmentation keeps the pose
            assert!(pair.positives.len() > 200, "{} positives", pair.positives.len());
            let max_m = f64::from(source.config.max_dist_overlap_m);
            for c in &pair.positives {
                let s = pair.src.position_f64(c.src as usize);
                let d = (t * s - pair.tgt.position_f64(c.tgt as usize)).norm();
                assert!(d <= max_m + 1e-4, "positive {c:?} is {d} m apart");
            }
            // Two views, not one scan twice: the source's points are not the target's moved.
            let tree = KdTree3::new(pair.tgt.positions()).unwrap();
            let moved = pair.src.transformed(&t);
            let coincide = moved
                .positions()
                .iter()
                .filter(|p| tree.nearest(p).distance_sq < 1e-6 * 1e-6)
                .count();
            assert!(coincide * 100 < moved.len(), "{coincide} of {} coincide", moved.len());
        }
    }

    fn cube() -> Arc<MeshBvh> {
        Arc::new(MeshBvh::unit_cube())
    }

    /// More than `min` positives, each within the positive distance under the pair's pose.
    fn assert_positives_exact(source: &SimulatedScans, pair: &TrainingPair, min: usize) {
        let t = pair.t_tgt_from_src.unwrap();
        assert!(pair.positives.len() > min, "{} positives", pair.positives.len());
        let max_m = f64::from(source.config.max_dist_overlap_m);
        for c in &pair.positives {
            let d = (t * pair.src.position_f64(c.src as usize)
                - pair.tgt.position_f64(c.tgt as usize))
            .norm();
            assert!(d <= max_m + 1e-4, "positive {c:?} is {d} m apart");
        }
    }

    #[test]
    fn laser_pairs_of_furnished_rooms_have_exact_positives() {
        let mut options = small_camera(2);
        options.laser.azimuth_steps = 600;
        options.laser_fraction = 1.0;
        options.meshes = vec![cube()];
        options.meshes_per_room = 6;
        let source = SimulatedScans::new(rigid_config(), options.clone()).unwrap();
        let pair = source.pair(0, 3).unwrap();
        assert_positives_exact(&source, &pair, 200);
        // A laser pair is not a camera pair: the same room and seed seen by the camera.
        let camera_only = SimulatedScans::new(
            rigid_config(),
            SimulatedOptions { laser_fraction: 0.0, ..options.clone() },
        )
        .unwrap();
        assert_ne!(camera_only.pair(0, 3).unwrap().src, pair.src);
        // Objects change what is seen.
        let bare = SimulatedScans::new(
            rigid_config(),
            SimulatedOptions { meshes: vec![], ..options.clone() },
        )
        .unwrap();
        assert_ne!(bare.pair(0, 3).unwrap().src, pair.src);
        assert!(
            SimulatedScans::new(
                rigid_config(),
                SimulatedOptions { laser_fraction: 1.5, ..options }
            )
            .is_err()
        );
    }

    #[test]
    fn object_pairs_see_one_object_alone_with_exact_positives() {
        let mut options = small_camera(2);
        options.meshes = vec![cube()];
        options.object_fraction = 1.0;
        options.object_diagonal_m = [1.5, 2.0];
        let source = SimulatedScans::new(rigid_config(), options.clone()).unwrap();
        let pair = source.pair(1, 6).unwrap();
        assert_positives_exact(&source, &pair, 100);
        // No room: every point of a scan lies within the object's half diagonal (plus the
        // grid and range noise) of one centre, far less than any room is across.
        for cloud in [&pair.src, &pair.tgt] {
            let centre = cloud.centroid().unwrap();
            let spread = (0..cloud.len())
                .map(|i| (cloud.position_f64(i) - centre).norm())
                .fold(0.0, f64::max);
            assert!(spread < 2.0 + 0.1, "points spread {spread} m from their centre");
        }
        let rooms = SimulatedScans::new(
            rigid_config(),
            SimulatedOptions { object_fraction: 0.0, ..options.clone() },
        )
        .unwrap();
        assert_ne!(rooms.pair(1, 6).unwrap().src, pair.src);
        assert_eq!(source.pair(1, 6).unwrap(), pair);
        let bad = |o: SimulatedOptions| SimulatedScans::new(rigid_config(), o).is_err();
        assert!(bad(SimulatedOptions { meshes: vec![], ..options.clone() }));
        assert!(bad(SimulatedOptions { object_fraction: 1.5, ..options.clone() }));
        assert!(bad(SimulatedOptions { object_diagonal_m: [2.0, 1.0], ..options.clone() }));
        assert!(bad(SimulatedOptions { max_object_turn_deg: 0.0, ..options }));
    }

    #[test]
    fn without_laser_pairs_the_laser_settings_change_nothing() {
        let options = small_camera(1);
        let other_laser = SimulatedOptions {
            laser: LaserScanner { rings: 4, ..options.laser },
            ..options.clone()
        };
        let a = SimulatedScans::new(rigid_config(), options).unwrap().pair(0, 4).unwrap();
        let b = SimulatedScans::new(rigid_config(), other_laser).unwrap().pair(0, 4).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn raw_scans_overlap_under_their_exact_pose_and_are_seeded() {
        let source = SimulatedScans::new(rigid_config(), small_camera(2)).unwrap();
        let pair = source.scans(1, 4).unwrap();
        assert!(pair.src.len() <= 160 * 120, "one point per pixel at most");
        // Raw: the pre-grid (2 cm) would leave far fewer points than the 160 × 120 image.
        assert!(pair.src.len() > 160 * 120 / 2, "{} points", pair.src.len());
        let max_m = source.config.max_dist_overlap_m;
        let found = aligned_positives(&pair.src, &pair.tgt, &pair.t_tgt_from_src, max_m).unwrap();
        let overlap = found.len() as f64 / pair.src.len() as f64;
        assert!(overlap > source.config.min_overlap_ratio, "overlap {overlap}");
        // A pose tilted by 17° about the sensor leaves the scans apart (a slide would not:
        // the floor and walls slide onto themselves): the returned pose is the one they obey.
        let off = pair.t_tgt_from_src * Isometry3::rotation(Vector3::x() * 0.3);
        let apart = aligned_positives(&pair.src, &pair.tgt, &off, max_m).unwrap();
        assert!(
            (apart.len() as f64) < 0.5 * found.len() as f64,
            "{} of {}",
            apart.len(),
            found.len()
        );
        let again = source.scans(1, 4).unwrap();
        assert_eq!(again.src.positions(), pair.src.positions());
        assert_eq!(again.t_tgt_from_src, pair.t_tgt_from_src);
        assert_ne!(source.scans(1, 5).unwrap().t_tgt_from_src, pair.t_tgt_from_src);
    }

    #[test]
    fn fused_views_add_the_moving_cameras_frames_in_the_first_frames_frame() {
        let single = SimulatedScans::new(rigid_config(), small_camera(2)).unwrap();
        let fused_options = SimulatedOptions { frames_per_view: 4, ..small_camera(2) };
        let fused = SimulatedScans::new(rigid_config(), fused_options).unwrap();
        let (one, four) = (single.scans(1, 4).unwrap(), fused.scans(1, 4).unwrap());
        assert!(four.src.len() > 2 * one.src.len(), "{} vs {}", four.src.len(), one.src.len());
        // The later frames lie on the surfaces the pose relates: as many of the fused source's
        // points have a target point near them under the pose as of the single frame's.
        let max_m = single.config.max_dist_overlap_m;
        let overlap = |p: &ScanPair| {
            let found = aligned_positives(&p.src, &p.tgt, &p.t_tgt_from_src, max_m).unwrap();
            found.len() as f64 / p.src.len() as f64
        };
        assert!(overlap(&four) > single.config.min_overlap_ratio, "{}", overlap(&four));
        let bad = SimulatedOptions { frames_per_view: 0, ..small_camera(1) };
        assert!(SimulatedScans::new(rigid_config(), bad).is_err());
        let bad = SimulatedOptions { frame_path_m: f64::NAN, ..small_camera(1) };
        assert!(SimulatedScans::new(rigid_config(), bad).is_err());
    }

    #[test]
    fn pairs_are_seeded_and_new_seeds_move_the_views() {
        let source = SimulatedScans::new(rigid_config(), small_camera(2)).unwrap();
        let a = source.pair(1, 9).unwrap();
        assert_eq!(a, source.pair(1, 9).unwrap());
        let b = source.pair(1, 10).unwrap();
        assert_ne!(a.t_tgt_from_src, b.t_tgt_from_src);
        assert!(source.pair(2, 9).is_err(), "index out of range");
    }

    #[test]
    fn bad_options_are_errors() {
        let bad = |f: fn(&mut SimulatedOptions)| {
            let mut o = small_camera(1);
            f(&mut o);
            SimulatedScans::new(rigid_config(), o).is_err()
        };
        assert!(bad(|o| o.scenes = 0));
        assert!(bad(|o| o.max_baseline_m = 0.0));
        assert!(bad(|o| o.max_baseline_m = f64::NAN));
        assert!(bad(|o| o.max_attempts = 0));
        let mut never = rigid_config();
        never.min_overlap_ratio = 0.999;
        let mut once = small_camera(1);
        once.max_attempts = 2;
        let err = SimulatedScans::new(never, once).unwrap().pair(0, 0).unwrap_err();
        assert!(matches!(err, Error::InsufficientOverlap { .. }), "{err}");
    }
}
