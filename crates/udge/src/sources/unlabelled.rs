//! UDGE pairs from a user's unlabelled scans: what a user runs to fine-tune on their own
//! data, with no pose.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use msreg_geometry::ports::{PairSource, TrainingPair};
use msreg_io::{Format, read_cloud};
use nalgebra::Point3;

use super::cache::BaseCache;
use super::{Normalization, check_index, pair_rng};
use crate::error::{Error, Result};
use crate::pair::{PairSynthesizer, SynthesizedPair};
use crate::presets::UdgeConfig;
use crate::tracked::TrackedCloud;

/// Where the scanner was, for the sensor-centred dropout of the ETH preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorPosition {
    /// Not known: a configuration with `fixed_sphere_dropout` then fails with
    /// [`Error::NoSensor`].
    Unknown,
    /// At the origin of each scan's frame (scans stored in their sensor frame, as the ETH
    /// `Hokuyo_*` local scans and depth-camera frames are).
    Origin,
}

/// How [`UnlabelledScans`] reads its files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanOptions {
    /// The scanner position.
    pub sensor: SensorPosition,
    /// Rescaling before the pre-grid (`UnitSphere` for object scans such as the bunny,
    /// with the ModelNet preset).
    pub normalization: Normalization,
    /// Prepared scans kept in memory (0: none; each costs about 16 bytes per point after the
    /// pre-grid).
    pub cache_scans: usize,
}

/// A folder (or list) of scans, each giving UDGE pairs (../shared/SPEC.md §3.2): pair `i`
/// is made from scan `i`. Files are read when first needed.
#[derive(Debug)]
pub struct UnlabelledScans {
    files: Vec<PathBuf>,
    synth: PairSynthesizer,
    options: ScanOptions,
    cache: BaseCache<TrackedCloud>,
}

impl UnlabelledScans {
    /// Every file of `dir` (not recursive) whose extension a cloud reader handles (PLY,
    /// PCD, XYZ/TXT/CSV/PTS, VTK, OFF, OBJ, optionally `.gz`), sorted by name.
    ///
    /// # Errors
    /// [`Error::Io`] if `dir` cannot be listed, [`Error::NoData`] if it holds no such file,
    /// [`Error::InvalidConfig`] for a bad configuration.
    pub fn from_dir(dir: &Path, config: UdgeConfig, options: ScanOptions) -> Result<Self> {
        let io = |source| Error::Io { path: dir.to_path_buf(), source };
        let mut files = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io)? {
            let path = entry.map_err(io)?.path();
            let hidden =
                path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'));
            if path.is_file() && !hidden && Format::from_path(&path).is_some() {
                files.push(path);
            }
        }
        files.sort();
        if files.is_empty() {
            return Err(Error::NoData {
                path: dir.to_path_buf(),
                what: "no point-cloud file (.ply, .pcd, .xyz, .txt, .csv, .pts, .vtk, .off, .obj)"
                    .into(),
            });
        }
        Self::from_files(files, config, options)
    }

    /// The given files, in that order.
    ///
    /// # Errors
    /// [`Error::NoData`] for an empty list, [`Error::InvalidConfig`] for a bad configuration.
    pub fn from_files(
        files: Vec<PathBuf>,
        config: UdgeConfig,
        options: ScanOptions,
    ) -> Result<Self> {
        if files.is_empty() {
            return Err(Error::NoData {
                path: PathBuf::new(),
                what: "an empty list of scans".into(),
            });
        }
        let synth = PairSynthesizer::new(config)?;
        Ok(Self { files, synth, options, cache: BaseCache::new(options.cache_scans) })
    }

    /// The scans, in pair order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The synthesiser (and through it the configuration).
    pub fn synthesizer(&self) -> &PairSynthesizer {
        &self.synth
    }

    /// Scan `index` as the base its pairs are made from (normalised, pre-gridded).
    ///
    /// # Errors
    /// [`Error::IndexOutOfRange`], [`Error::File`] if the file cannot be read, and as
    /// [`PairSynthesizer::prepare_base`].
    pub fn base(&self, index: usize) -> Result<Arc<TrackedCloud>> {
        check_index(index, self.files.len())?;
        self.cache.get_or_load(index, || {
            let cloud = read_cloud(&self.files[index])?;
            let mut sensor = [Point3::origin()];
            let cloud = self.options.normalization.apply(cloud, &mut sensor)?;
            let tracked = TrackedCloud::new(cloud)?;
            let tracked = match self.options.sensor {
                SensorPosition::Origin => tracked.with_sensor(sensor[0]),
                SensorPosition::Unknown => tracked,
            };
            self.synth.prepare_base(tracked)
        })
    }

    /// Pair `index` under `seed` with its provenance (the traces the tests check).
    ///
    /// # Errors
    /// As [`UnlabelledScans::base`]; [`PairSynthesizer::synthesize`]'s, as [`Error::Scan`]
    /// naming the file.
    pub fn synthesize(&self, index: usize, seed: u64) -> Result<SynthesizedPair> {
        let base = self.base(index)?;
        self.synth.synthesize(&base, &mut pair_rng(seed, index)).map_err(|source| Error::Scan {
            path: self.files[index].clone(),
            source: Box::new(source),
        })
    }
}

impl PairSource for UnlabelledScans {
    type Error = Error;

    fn len(&self) -> usize {
        self.files.len()
    }

    fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair> {
        self.synthesize(index, seed).map(|s| s.pair)
    }
}
