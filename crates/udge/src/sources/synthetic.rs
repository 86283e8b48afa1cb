//! ModelNet-like pre-training shapes (../shared/SPEC.md §3.5): mesh files sampled to
//! 10 000 points with normals, ModelNet40 `*_normal_resampled` folders when a user has them,
//! procedural shapes and simulated scans of procedural rooms; every cloud normalised into
//! the unit sphere, as ModelNet is.

use std::path::{Path, PathBuf};

use msreg_geometry::PointCloud;
use msreg_geometry::neighbors::KdTree3;
use msreg_geometry::normals::{NormalConfig, NormalOrientation, estimate_normals};
use msreg_geometry::ports::{PairSource, TrainingPair};
use msreg_geometry::synthetic::{DepthCamera, IndoorScene, look_at};
use msreg_io::{Format, read_cloud, read_mesh, sample_surface};
use nalgebra::{Point3, Vector3};
use rand::seq::index::sample;
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use super::cache::BaseCache;
use super::procedural::procedural_shape;
use super::{Normalization, check_index, pair_rng};
use crate::error::{Error, Result, invalid};
use crate::pair::{PairSynthesizer, SynthesizedPair};
use crate::presets::UdgeConfig;
use crate::tracked::TrackedCloud;

/// Which ModelNet class list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelNetClasses {
    /// ModelNet10 (what the reference's `modelnet_sparse_ss` uses).
    Ten,
    /// ModelNet40.
    Forty,
}

/// A split of `modelnet40_normal_resampled`: the list `modelnet{10,40}_{train,test}.txt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelNetSplit {
    /// The class list.
    pub classes: ModelNetClasses,
    /// `true` for the train list, `false` for the test list.
    pub train: bool,
}

impl ModelNetSplit {
    fn list_name(self) -> String {
        let n = match self.classes {
            ModelNetClasses::Ten => 10,
            ModelNetClasses::Forty => 40,
        };
        format!("modelnet{n}_{}.txt", if self.train { "train" } else { "test" })
    }
}

/// The size of the generated part of a [`SyntheticShapes`] set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShapeOptions {
    /// Points per shape (ModelNet: 10 000).
    pub points_per_shape: usize,
    /// Procedural shapes ([`procedural_shape`]) after the files.
    pub procedural_shapes: usize,
    /// Simulated depth scans of procedural rooms after those.
    pub indoor_scenes: usize,
    /// Prepared shapes kept in memory.
    pub cache_shapes: usize,
    /// Seed of the generated shapes (shape `i` depends only on it and `i`).
    pub shape_seed: u64,
}

/// What shape `i` of a [`SyntheticShapes`] set is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShapeKind {
    /// A mesh file, surface-sampled.
    Mesh(PathBuf),
    /// A point file with normals (`x,y,z,nx,ny,nz`, ModelNet's resampled txt).
    Points(PathBuf),
    /// Procedural shape number `k`.
    Procedural(u64),
    /// Procedural room scan number `k`.
    Scene(u64),
}

/// ModelNet-like pre-training shapes; pair `i` is made from shape `i` (two copies of it,
/// ../shared/SPEC.md §3.2), and shape `i` is the same for every seed.
#[derive(Debug)]
pub struct SyntheticShapes {
    files: Vec<ShapeKind>,
    options: ShapeOptions,
    synth: PairSynthesizer,
    cache: BaseCache<TrackedCloud>,
}

impl SyntheticShapes {
    /// Only generated shapes (add files with [`SyntheticShapes::with_mesh_dir`] and
    /// [`SyntheticShapes::with_modelnet`]).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a bad configuration or `points_per_shape == 0`.
    pub fn new(config: UdgeConfig, options: ShapeOptions) -> Result<Self> {
        if options.points_per_shape == 0 {
            return Err(invalid("points_per_shape", 0, "must be at least 1"));
        }
        let synth = PairSynthesizer::new(config)?;
        Ok(Self { files: Vec::new(), options, synth, cache: BaseCache::new(options.cache_shapes) })
    }

    /// Adds every mesh file of `dir` (OFF, OBJ, PLY, optionally `.gz`; not recursive),
    /// sorted by name.
    ///
    /// # Errors
    /// [`Error::Io`] if `dir` cannot be listed, [`Error::NoData`] if it holds no mesh.
    pub fn with_mesh_dir(mut self, dir: &Path) -> Result<Self> {
        let io = |source| Error::Io { path: dir.to_path_buf(), source };
        let mut found = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io)? {
            let path = entry.map_err(io)?.path();
            if path.is_file() && Format::from_path(&path).is_some_and(Format::carries_faces) {
                found.push(path);
            }
        }
        found.sort();
        if found.is_empty() {
            return Err(Error::NoData {
                path: dir.to_path_buf(),
                what: "no mesh (.off, .obj, .ply)".into(),
            });
        }
        self.files.extend(found.into_iter().map(ShapeKind::Mesh));
        Ok(self)
    }

    /// Adds the shapes of a `modelnet40_normal_resampled` folder listed by `split`
    /// (`root/<class>/<name>.txt` for every `<name>` of the list file).
    ///
    /// # Errors
    /// [`Error::Io`] if the list cannot be read, [`Error::NoData`] if a listed file is
    /// missing or the list is empty.
    pub fn with_modelnet(mut self, root: &Path, split: ModelNetSplit) -> Result<Self> {
        let list = root.join(split.list_name());
        let text = std::fs::read_to_string(&list)
            .map_err(|source| Error::Io { path: list.clone(), source })?;
        let mut found = Vec::new();
        for name in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            // `airplane_0001` lives in `airplane/`; class names contain `_` (`night_stand`).
            let class = name.rsplit_once('_').map_or(name, |(c, _)| c);
            let path = root.join(class).join(format!("{name}.txt"));
            if !path.is_file() {
                return Err(Error::NoData { path, what: format!("listed in {}", list.display()) });
            }
            found.push(ShapeKind::Points(path));
        }
        if found.is_empty() {
            return Err(Error::NoData { path: list, what: "an empty shape list".into() });
        }
        self.files.extend(found);
        Ok(self)
    }

    /// What shape `index` is.
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`].
    pub fn kind(&self, index: usize) -> Result<ShapeKind> {
        check_index(index, self.len())?;
        let n_files = self.files.len();
        let n_proc = self.options.procedural_shapes;
        Ok(if index < n_files {
            self.files[index].clone()
        } else if index < n_files + n_proc {
            ShapeKind::Procedural((index - n_files) as u64)
        } else {
            ShapeKind::Scene((index - n_files - n_proc) as u64)
        })
    }

    /// Shape `index`: `points_per_shape` points (with normals), in the unit sphere.
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`], [`Error::File`] for an unreadable file or a mesh
    /// without area.
    pub fn shape(&self, index: usize) -> Result<PointCloud> {
        let n = self.options.points_per_shape;
        let shape_seed =
            self.options.shape_seed ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let cloud = match self.kind(index)? {
            ShapeKind::Mesh(path) => sample_surface(&read_mesh(&path)?, n, shape_seed)?,
            ShapeKind::Points(path) => read_cloud(&path)?,
            ShapeKind::Procedural(k) => {
                sample_surface(&procedural_shape(self.options.shape_seed ^ k)?, n, shape_seed)?
            }
            ShapeKind::Scene(k) => scene_scan(self.options.shape_seed ^ k, n)?,
        };
        Normalization::UnitSphere.apply(cloud, &mut [])
    }

    /// The synthesiser.
    pub fn synthesizer(&self) -> &PairSynthesizer {
        &self.synth
    }

    /// Pair `index` under `seed` with its provenance.
    ///
    /// # Errors
    /// As [`SyntheticShapes::shape`] and [`PairSynthesizer::synthesize`].
    pub fn synthesize(&self, index: usize, seed: u64) -> Result<SynthesizedPair> {
        let base = self.cache.get_or_load(index, || {
            self.synth.prepare_base(TrackedCloud::new(self.shape(index)?)?)
        })?;
        self.synth.synthesize(&base, &mut pair_rng(seed, index))
    }
}

/// A depth scan of room `seed` from a random viewpoint, `n` points (fewer if the scan has
/// fewer), with normals towards the sensor.
fn scene_scan(seed: u64, n: usize) -> Result<PointCloud> {
    let scene = IndoorScene::random(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ca1_ab1e);
    let room = scene.room_size_m;
    let eye = Point3::new(
        rng.random_range(0.5..room.x - 0.5),
        rng.random_range(0.5..room.y - 0.5),
        rng.random_range(1.0..2.0),
    );
    let target = Point3::new(
        rng.random_range(0.0..room.x),
        rng.random_range(0.0..room.y),
        rng.random_range(0.2..1.2),
    );
    // A target right below the eye makes the view direction parallel to "up".
    let target = if (target - eye).xy().norm() < 0.5 {
        target + Vector3::new(1.0, 0.0, 0.0)
    } else {
        target
    };
    let scan = DepthCamera::kinect_like().scan(&scene, &look_at(eye, target), seed)?;
    let keep: Vec<u32> = if scan.len() > n {
        let mut picked: Vec<u32> =
            sample(&mut rng, scan.len(), n).into_iter().map(|i| i as u32).collect();
        picked.sort_unstable();
        picked
    } else {
        (0..scan.len() as u32).collect()
    };
    let cloud = scan.select(&keep)?;
    let tree = KdTree3::new(cloud.positions())?;
    let normals = estimate_normals(
        &cloud,
        &tree,
        &NormalConfig {
            radius_m: 0.15,
            max_neighbors: 30,
            orientation: NormalOrientation::TowardsViewpoint(Point3::origin()),
        },
    )?;
    Ok(cloud.with_normals(normals)?)
}

impl PairSource for SyntheticShapes {
    type Error = Error;

    fn len(&self) -> usize {
        self.files.len() + self.options.procedural_shapes + self.options.indoor_scenes
    }

    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair> {
        self.synthesize(index, seed).map(|s| s.pair)
    }
}
