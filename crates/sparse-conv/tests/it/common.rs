//! Seeded random inputs and comparison helpers shared by the tests.

use candle_core::{DType, Device, Tensor};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use msreg_sparse_conv::VoxelCoord;

pub(crate) fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Distinct voxels of a random `(-extent..extent)³` grid in `batches` clouds, each occupied
/// with probability `density`, in a shuffled order, coordinates multiplied by `scale`.
pub(crate) fn random_voxels(
    rng: &mut ChaCha8Rng,
    batches: i32,
    extent: i32,
    density: f64,
    scale: i32,
) -> Vec<VoxelCoord> {
    let mut out = vec![];
    for b in 0..batches {
        for x in -extent..extent {
            for y in -extent..extent {
                for z in -extent..extent {
                    if rng.random::<f64>() < density {
                        out.push(VoxelCoord::new(b, x * scale, y * scale, z * scale));
                    }
                }
            }
        }
    }
    // Shuffle so that SparseTensor::new has to sort.
    for i in (1..out.len()).rev() {
        let j = rng.random_range(0..=i);
        out.swap(i, j);
    }
    out
}

pub(crate) fn random_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect()
}

pub(crate) fn random_tensor(rng: &mut ChaCha8Rng, shape: &[usize], dtype: DType) -> Tensor {
    let n = shape.iter().product();
    Tensor::from_vec(random_vec(rng, n), shape, &Device::Cpu).unwrap().to_dtype(dtype).unwrap()
}

pub(crate) fn flat(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap()
}

/// Largest absolute difference, divided by `max(1, max |b|)`.
pub(crate) fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "lengths differ");
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

#[track_caller]
pub(crate) fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    let d = rel_diff(a, b);
    assert!(d <= tol, "{what}: relative difference {d:e} > {tol:e}");
}
