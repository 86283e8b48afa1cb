//! The sparse-convolution benchmark behind `cargo xtask bench sparse-conv`.
//!
//! [`run`] times, on a dedicated rayon pool of the requested size, the kernel-map build and
//! the forward and forward+backward passes of a 3×3×3 submanifold convolution for each
//! (scene, channel count), plus a dense-GEMM ceiling on the same pool. The report
//! serialises to the JSON keys the peer scripts under `bench/peers/` print. Scenes are voxel
//! lists, so file IO (the 3DMatch fragment) stays with the caller.

use std::sync::Arc;
use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::conv::{ConvDirection, sparse_conv, sparse_conv_data_grad, sparse_conv_weight_grad};
use crate::coords::{CoordSet, VoxelCoord};
use crate::error::{Error, Result};
use crate::kernel_map::KernelMap;
use crate::matmul::dense_matmul_f32;

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Size of the rayon pool every case runs on.
    pub threads: usize,
    /// `c_in = c_out` of each case (the issue asks for 32, 64 and 128).
    pub channels: Vec<usize>,
    /// Timed repetitions per measurement; the median is reported.
    pub repeats: usize,
    /// Named voxel sets (for example `synthetic_indoor_2.5cm` and a 3DMatch fragment).
    pub scenes: Vec<(String, Vec<VoxelCoord>)>,
}

/// One (scene, channels) measurement. Times are medians in milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct BenchCase {
    /// Scene name.
    pub scene: String,
    /// Number of voxels.
    pub voxels: usize,
    /// Kernel-map pairs of the 3×3×3 submanifold map.
    pub pairs: usize,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Forward pass.
    pub fwd_ms: f64,
    /// Forward pass plus backward pass (data and weight gradients).
    pub fwd_bwd_ms: f64,
    /// Kernel-map construction (sorted keys to rulebook).
    pub kmap_ms: f64,
    /// The data-gradient kernel alone (part of `fwd_bwd_ms`).
    pub bwd_data_ms: f64,
    /// The weight-gradient kernel alone (part of `fwd_bwd_ms`).
    pub bwd_weight_ms: f64,
    /// `2 · pairs · cin · cout / fwd time`.
    pub gflops_fwd: f64,
    /// `gflops_fwd / dense_gemm_gflops`.
    pub frac_of_dense_gemm: f64,
    /// Dense `voxels × cin × cout` GEMM on the same pool: the same FLOPs without the
    /// gather/scatter, a tighter ceiling than the square product.
    pub dense_skinny_gflops: f64,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Engine name.
    pub engine: String,
    /// Pool size.
    pub threads: usize,
    /// A 2048³ f32 GEMM (gemm crate, the kernels candle uses) on the same pool.
    pub dense_gemm_gflops: f64,
    /// One entry per (scene, channels).
    pub cases: Vec<BenchCase>,
}

fn median(mut times: Vec<f64>) -> f64 {
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn median_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?; // warm-up: page faults, gemm's packing buffers
    let mut times = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(times))
}

/// GFLOP/s of an `m × n × k` GEMM that took `ms`.
fn gemm_gflops_at(m: usize, n: usize, k: usize, ms: f64) -> f64 {
    2.0 * (m * n * k) as f64 / (ms * 1e6)
}

fn gemm_gflops(m: usize, n: usize, k: usize, threads: usize, repeats: usize) -> Result<f64> {
    let lhs = vec![0.5f32; m * k];
    let rhs = vec![0.25f32; k * n];
    let mut dst = vec![0.0f32; m * n];
    let ms = median_ms(repeats, || {
        dense_matmul_f32(m, n, k, &mut dst, &lhs, &rhs, threads);
        Ok(())
    })?;
    Ok(gemm_gflops_at(m, n, k, ms))
}

/// A rayon pool of `threads` for the benchmark entry point `op`.
fn pool(threads: usize, op: &'static str) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| Error::Unsupported { op, detail: e.to_string() })
}

/// Random features (`n × c`) and 3×3×3 weights (`27 × c × c`) in [-0.5, 0.5).
fn random_inputs(rng: &mut ChaCha8Rng, n: usize, c: usize) -> Result<(Tensor, Tensor)> {
    let x_data: Vec<f32> = (0..n * c).map(|_| rng.random::<f32>() - 0.5).collect();
    let w_data: Vec<f32> = (0..27 * c * c).map(|_| rng.random::<f32>() - 0.5).collect();
    Ok((
        Tensor::from_vec(x_data, (n, c), &Device::Cpu)?,
        Tensor::from_vec(w_data, (27, c, c), &Device::Cpu)?,
    ))
}

/// Runs every case of `config` on a rayon pool of `config.threads`.
///
/// candle runs its element-wise ops (autograd's gradient accumulation, the loss of the
/// forward + backward case) on a pool of its own, sized once from `CANDLE_NUM_THREADS` (else
/// the core count): set it to `config.threads` before the first candle op for a true
/// `threads`-thread figure (`cargo xtask bench sparse-conv` does).
///
/// # Errors
/// [`Error::Unsupported`] if the pool cannot be built; coordinate errors for invalid scenes.
pub fn run(config: &BenchConfig) -> Result<BenchReport> {
    pool(config.threads, "bench::run")?.install(|| {
        let threads = config.threads.max(1);
        let dense = gemm_gflops(2048, 2048, 2048, threads, config.repeats.min(3))?;
        let mut cases = vec![];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (scene, voxels) in &config.scenes {
            let (set, _) = CoordSet::from_coords(voxels)?;
            let kmap_ms =
                median_ms(config.repeats, || KernelMap::build(&set, &set, 3, 1).map(drop))?;
            let map = Arc::new(KernelMap::build(&set, &set, 3, 1)?);
            let n = set.len();
            for &c in &config.channels {
                let (x, w) = random_inputs(&mut rng, n, c)?;
                let fwd_ms = median_ms(config.repeats, || {
                    sparse_conv(&x, &w, &map, ConvDirection::Forward).map(drop)
                })?;
                let (xv, wv) = (Var::from_tensor(&x)?, Var::from_tensor(&w)?);
                let fwd_bwd_ms = median_ms(config.repeats, || {
                    let y =
                        sparse_conv(xv.as_tensor(), wv.as_tensor(), &map, ConvDirection::Forward)?;
                    y.sum_all()?.backward()?;
                    Ok(())
                })?;
                let bwd_data_ms = median_ms(config.repeats, || {
                    sparse_conv_data_grad(&x, &w, &map, ConvDirection::Forward).map(drop)
                })?;
                let bwd_weight_ms = median_ms(config.repeats, || {
                    sparse_conv_weight_grad(&x, &x, &map, ConvDirection::Forward).map(drop)
                })?;
                let pairs = map.num_pairs();
                let gflops_fwd = 2.0 * (pairs * c * c) as f64 / (fwd_ms * 1e6);
                cases.push(BenchCase {
                    scene: scene.clone(),
                    voxels: n,
                    pairs,
                    cin: c,
                    cout: c,
                    fwd_ms,
                    fwd_bwd_ms,
                    kmap_ms,
                    bwd_data_ms,
                    bwd_weight_ms,
                    gflops_fwd,
                    frac_of_dense_gemm: gflops_fwd / dense,
                    dense_skinny_gflops: gemm_gflops(n, c, c, threads, config.repeats)?,
                });
            }
        }
        Ok(BenchReport {
            engine: "msreg-sparse-conv".into(),
            threads,
            dense_gemm_gflops: dense,
            cases,
        })
    })
}

/// One (scene, channels) case of [`scaling`]: medians in milliseconds at 1 thread and at
/// `threads`, the two timed in alternation.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingCase {
    /// Scene name.
    pub scene: String,
    /// Number of voxels.
    pub voxels: usize,
    /// `c_in = c_out`.
    pub channels: usize,
    /// Forward pass, 1 thread.
    pub fwd_ms_1: f64,
    /// Forward pass, `threads` threads.
    pub fwd_ms_n: f64,
    /// Forward + backward, 1 thread.
    pub fwd_bwd_ms_1: f64,
    /// Forward + backward, `threads` threads.
    pub fwd_bwd_ms_n: f64,
    /// `fwd_ms_1 / fwd_ms_n`.
    pub fwd_speedup: f64,
    /// `fwd_bwd_ms_1 / fwd_bwd_ms_n`.
    pub fwd_bwd_speedup: f64,
    /// The 2048³ GEMM ceiling on 1 thread and on `threads`, timed right after this case: a
    /// core taken by something else during the case shows here, where the run's first
    /// ceiling would miss it.
    pub dense_gemm_gflops: [f64; 2],
}

/// The whole [`scaling`] run.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingReport {
    /// Engine name.
    pub engine: String,
    /// The multi-thread pool's size.
    pub threads: usize,
    /// The 2048³ GEMM ceiling on 1 thread and on `threads`, timed in alternation too.
    pub dense_gemm_gflops: [f64; 2],
    /// One entry per (scene, channels).
    pub cases: Vec<ScalingCase>,
}

/// Medians of `f` on each of two pools, the pools taking turns every repetition, so that a
/// machine whose speed drifts over minutes (a shared host) slows both sides alike.
fn alternating_ms(
    repeats: usize,
    pools: &[rayon::ThreadPool; 2],
    f: &mut (dyn FnMut() -> Result<()> + Send),
) -> Result<[f64; 2]> {
    for pool in pools {
        pool.install(&mut *f)?; // warm-up: page faults, gemm's packing buffers
    }
    let mut times = [Vec::new(), Vec::new()];
    for _ in 0..repeats.max(1) {
        for (pool, t) in pools.iter().zip(&mut times) {
            let start = Instant::now();
            pool.install(&mut *f)?;
            t.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(times.map(median))
}

/// The 2-against-1-thread comparison of [`run`]'s forward and forward + backward cases, both
/// thread counts in one process and timed in alternation (`config.threads` is the larger
/// pool). Separate processes minutes apart saw the shared machine at different speeds, which
/// moved the ratio by ±10 %.
///
/// candle's element-wise pool (autograd's glue) is one per process: run this with
/// `CANDLE_NUM_THREADS=1`, so the multi-thread side gets no help there and its speed-up is a
/// lower bound (`cargo xtask bench sparse-conv --scaling` does).
///
/// # Errors
/// As [`run`].
pub fn scaling(config: &BenchConfig) -> Result<ScalingReport> {
    let threads = config.threads.max(1);
    let pools = [pool(1, "bench::scaling")?, pool(threads, "bench::scaling")?];
    let side = 2048;
    let (lhs, rhs) = (vec![0.5f32; side * side], vec![0.25f32; side * side]);
    let mut dst = vec![0.0f32; side * side];
    let mut ceilings = || -> Result<[f64; 2]> {
        let gemm_ms = alternating_ms(config.repeats.min(3), &pools, &mut || {
            let t = rayon::current_num_threads();
            dense_matmul_f32(side, side, side, &mut dst, &lhs, &rhs, t);
            Ok(())
        })?;
        Ok(gemm_ms.map(|ms| gemm_gflops_at(side, side, side, ms)))
    };
    let dense_gemm_gflops = ceilings()?;
    let mut cases = vec![];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (scene, voxels) in &config.scenes {
        let (set, _) = CoordSet::from_coords(voxels)?;
        let map = Arc::new(KernelMap::build(&set, &set, 3, 1)?);
        let n = set.len();
        for &c in &config.channels {
            let (x, w) = random_inputs(&mut rng, n, c)?;
            let (xv, wv) = (Var::from_tensor(&x)?, Var::from_tensor(&w)?);
            let forward =
                || sparse_conv(xv.as_tensor(), wv.as_tensor(), &map, ConvDirection::Forward);
            let fwd = alternating_ms(config.repeats, &pools, &mut || forward().map(drop))?;
            let fwd_bwd = alternating_ms(config.repeats, &pools, &mut || {
                forward()?.sum_all()?.backward()?;
                Ok(())
            })?;
            cases.push(ScalingCase {
                scene: scene.clone(),
                voxels: n,
                channels: c,
                fwd_ms_1: fwd[0],
                fwd_ms_n: fwd[1],
                fwd_bwd_ms_1: fwd_bwd[0],
                fwd_bwd_ms_n: fwd_bwd[1],
                fwd_speedup: fwd[0] / fwd[1],
                fwd_bwd_speedup: fwd_bwd[0] / fwd_bwd[1],
                dense_gemm_gflops: ceilings()?,
            });
        }
    }
    Ok(ScalingReport { engine: "msreg-sparse-conv".into(), threads, dense_gemm_gflops, cases })
}

/// A synthetic indoor scene voxelised at `voxel_size_m`: the floor and two walls of a
/// 3.4 m × 2.6 m × 2.3 m room and a few boxes, every surface one voxel thick with a random
/// second layer (sensor noise) on a fraction `noise_layer` of its cells. Deterministic in
/// `seed`. At 2.5 cm and `noise_layer = 0.25` this gives about 50k voxels and 13 pairs per
/// voxel in a 3×3×3 submanifold map, like a real 3DMatch fragment.
pub fn synthetic_indoor_scene(voxel_size_m: f64, noise_layer: f64, seed: u64) -> Vec<VoxelCoord> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cells = |m: f64| (m / voxel_size_m).round() as i32;
    let (lx, ly, lz) = (cells(3.4), cells(2.6), cells(2.3));
    let mut set = std::collections::BTreeSet::new();
    let surface = |set: &mut std::collections::BTreeSet<VoxelCoord>,
                   c: [i32; 3],
                   normal: usize,
                   rng: &mut ChaCha8Rng| {
        set.insert(VoxelCoord::new(0, c[0], c[1], c[2]));
        if rng.random::<f64>() < noise_layer {
            let mut d = c;
            d[normal] += if rng.random::<bool>() { 1 } else { -1 };
            set.insert(VoxelCoord::new(0, d[0], d[1], d[2]));
        }
    };
    // Floor (z = 0) and the walls x = 0 and y = 0, centred on the origin.
    let (ox, oy) = (-lx / 2, -ly / 2);
    for a in 0..lx {
        for b in 0..ly {
            surface(&mut set, [ox + a, oy + b, 0], 2, &mut rng);
        }
    }
    for a in 0..lx {
        for h in 0..lz {
            surface(&mut set, [ox + a, oy, h], 1, &mut rng);
        }
    }
    for b in 0..ly {
        for h in 0..lz {
            surface(&mut set, [ox, oy + b, h], 0, &mut rng);
        }
    }
    // Boxes on the floor: top and four sides.
    for (bx, by, s, h) in [(0.5, 0.3, 0.5, 0.8), (-1.0, 0.6, 0.4, 0.45), (1.2, -0.8, 0.6, 0.7)] {
        let (x0, y0, s, h) = (cells(bx), cells(by), cells(s), cells(h));
        for a in 0..s {
            for b in 0..s {
                surface(&mut set, [x0 + a, y0 + b, h], 2, &mut rng);
            }
            for z in 0..h {
                surface(&mut set, [x0 + a, y0, z], 1, &mut rng);
                surface(&mut set, [x0 + a, y0 + s, z], 1, &mut rng);
                surface(&mut set, [x0, y0 + a, z], 0, &mut rng);
                surface(&mut set, [x0 + s, y0 + a, z], 0, &mut rng);
            }
        }
    }
    set.into_iter().collect()
}

/// The voxel file the peer scripts read (`bench/peers/*.py --voxels`): one voxel per line,
/// `batch x y z`, so both sides of a run use the very same set.
pub fn voxels_to_text(voxels: &[VoxelCoord]) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(voxels.len() * 16);
    for v in voxels {
        // Writing to a String cannot fail.
        let _ = writeln!(s, "{} {} {} {}", v.batch, v.x, v.y, v.z);
    }
    s
}

/// Voxelises points (metres) at `voxel_size_m`: the distinct `floor(p / voxel_size_m)` cells,
/// sorted, in batch 0 — how the benchmark turns a 3DMatch fragment into a voxel set.
pub fn voxelize_points(points: &[[f32; 3]], voxel_size_m: f64) -> Vec<VoxelCoord> {
    let cell = |v: f32| (f64::from(v) / voxel_size_m).floor() as i32;
    let set: std::collections::BTreeSet<VoxelCoord> =
        points.iter().map(|p| VoxelCoord::new(0, cell(p[0]), cell(p[1]), cell(p[2]))).collect();
    set.into_iter().collect()
}
