//! The fused convolution against (a) a dense reference computed on a dense grid from the
//! SPEC §1.4 definitions, (b) finite differences in f64, (c) the slow candle-op reference;
//! plus thread-count independence and odd shapes.

use std::collections::BTreeSet;
use std::sync::Arc;

use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;

use msreg_sparse_conv::{
    ConvPlan, Error, KernelMapCache, SparseConv3d, SparseConvConfig, SparseModule as _,
    SparseTensor, VoxelCoord, plan_conv, sparse_conv, sparse_conv_slow,
};

use crate::common::{assert_close, flat, random_tensor, random_vec, random_voxels, rng};

#[derive(Debug, Clone, Copy)]
enum Kind {
    Submanifold,
    Strided,
    Transposed,
}

/// Every (kind, kernel, stride) the engine supports in MS-SVConv and around it.
const CASES: &[(Kind, usize, u32)] = &[
    (Kind::Submanifold, 1, 1),
    (Kind::Submanifold, 2, 1),
    (Kind::Submanifold, 3, 1),
    (Kind::Submanifold, 4, 1),
    (Kind::Submanifold, 5, 1),
    (Kind::Strided, 1, 2),
    (Kind::Strided, 2, 2),
    (Kind::Strided, 3, 2),
    (Kind::Transposed, 1, 1),
    (Kind::Transposed, 3, 1),
    (Kind::Transposed, 5, 1),
    (Kind::Transposed, 2, 2),
    (Kind::Transposed, 3, 2),
];

/// A convolution's input tensor and plan, plus the voxel lists the reference needs.
struct Setup {
    input: SparseTensor,
    plan: ConvPlan,
    /// Stride of the forward map's input (offsets are multiples of it).
    offset_scale: i32,
}

/// Builds the input of one case on random voxels (finest stride `ts`) with `c_in` channels.
fn setup(
    rng: &mut ChaCha8Rng,
    (kind, k, stride): (Kind, usize, u32),
    extent: i32,
    ts: u32,
    c_in: usize,
    dtype: DType,
) -> Setup {
    let voxels = random_voxels(rng, 2, extent, 0.35, ts as i32);
    let (set, _) = msreg_sparse_conv::CoordSet::from_coords(&voxels).unwrap();
    let feats = random_tensor(rng, &[set.len(), c_in], dtype);
    let fine = SparseTensor::from_sorted(set, feats, ts, Arc::new(KernelMapCache::new())).unwrap();
    match kind {
        Kind::Submanifold => {
            let plan = plan_conv(&fine, SparseConvConfig::submanifold(k)).unwrap();
            Setup { input: fine, plan, offset_scale: ts as i32 }
        }
        Kind::Strided => {
            let plan = plan_conv(&fine, SparseConvConfig::strided(k, stride)).unwrap();
            Setup { input: fine, plan, offset_scale: ts as i32 }
        }
        Kind::Transposed if stride == 1 => {
            let plan = plan_conv(&fine, SparseConvConfig::transposed(k, 1)).unwrap();
            Setup { input: fine, plan, offset_scale: ts as i32 }
        }
        Kind::Transposed => {
            // The encoder's strided convolution registers the coarse set first.
            let enc = plan_conv(&fine, SparseConvConfig::strided(3, stride)).unwrap();
            let feats = random_tensor(rng, &[enc.out_coords.len(), c_in], dtype);
            let coarse = SparseTensor::from_sorted(
                enc.out_coords,
                feats,
                enc.out_stride,
                Arc::clone(fine.cache()),
            )
            .unwrap();
            let plan = plan_conv(&coarse, SparseConvConfig::transposed(k, stride)).unwrap();
            assert_eq!(plan.out_coords.id(), fine.coords().id());
            Setup { input: coarse, plan, offset_scale: ts as i32 }
        }
    }
}

/// Flat kernel index of per-axis offset steps `d`: x fastest for odd kernels (SPEC §1.4),
/// z fastest for even ones (torchsparse v1.2 `KernelRegion`).
fn kernel_index(d: [i32; 3], k: i32) -> usize {
    let lo = if k % 2 == 1 { -(k / 2) } else { -(k / 2) + 1 };
    let [x, y, z] = d.map(|v| v - lo);
    if k % 2 == 1 { ((z * k + y) * k + x) as usize } else { ((x * k + y) * k + z) as usize }
}

/// The SPEC §1.4 definitions evaluated on a dense grid, in f64:
/// forward `out[p] = Σ_δ in[p + δ]·W[δ]`, transposed `out[p] = Σ_δ in[p − δ]·W[δ]`.
#[allow(clippy::too_many_arguments)]
fn dense_reference(
    in_coords: &[VoxelCoord],
    x: &[f64],
    c_in: usize,
    out_coords: &[VoxelCoord],
    w: &[f64],
    c_out: usize,
    k: usize,
    offset_scale: i32,
    transposed: bool,
) -> Vec<f64> {
    let all = in_coords.iter().chain(out_coords);
    let lo = all.clone().fold(i32::MAX, |m, c| m.min(c.x).min(c.y).min(c.z)) - 8 * offset_scale;
    let hi = all.clone().fold(i32::MIN, |m, c| m.max(c.x).max(c.y).max(c.z)) + 8 * offset_scale;
    let batches = all.fold(0, |m, c| m.max(c.batch)) as usize + 1;
    let side = (hi - lo + 1) as usize;
    let cell = |b: i32, x: i32, y: i32, z: i32| -> Option<usize> {
        let inside = |v: i32| v >= lo && v <= hi;
        (inside(x) && inside(y) && inside(z)).then(|| {
            (((b as usize * side + (x - lo) as usize) * side + (y - lo) as usize) * side
                + (z - lo) as usize)
                * c_in
        })
    };
    let mut grid = vec![0.0; batches * side.pow(3) * c_in];
    for (r, c) in in_coords.iter().enumerate() {
        let at = cell(c.batch, c.x, c.y, c.z).unwrap();
        grid[at..at + c_in].copy_from_slice(&x[r * c_in..(r + 1) * c_in]);
    }
    let ki = k as i32;
    let lo_step = if ki % 2 == 1 { -(ki / 2) } else { -(ki / 2) + 1 };
    let steps: Vec<i32> = (lo_step..=ki / 2).collect();
    let sign = if transposed { -1 } else { 1 };
    let mut out = vec![0.0; out_coords.len() * c_out];
    for (r, p) in out_coords.iter().enumerate() {
        for &dz in &steps {
            for &dy in &steps {
                for &dx in &steps {
                    let s = sign * offset_scale;
                    let Some(at) = cell(p.batch, p.x + s * dx, p.y + s * dy, p.z + s * dz) else {
                        continue;
                    };
                    let wk = kernel_index([dx, dy, dz], ki) * c_in * c_out;
                    for a in 0..c_in {
                        let v = grid[at + a];
                        for b in 0..c_out {
                            out[r * c_out + b] += v * w[wk + a * c_out + b];
                        }
                    }
                }
            }
        }
    }
    out
}

fn floor_coords(coords: &[VoxelCoord], cell: i32) -> Vec<VoxelCoord> {
    let f = |v: i32| v.div_euclid(cell) * cell;
    let set: BTreeSet<VoxelCoord> =
        coords.iter().map(|c| VoxelCoord::new(c.batch, f(c.x), f(c.y), f(c.z))).collect();
    set.into_iter().collect()
}

#[test]
fn every_kind_matches_the_dense_reference_at_strides_1_and_2() {
    let mut rng = rng(11);
    for &case in CASES {
        for ts in [1u32, 2] {
            let (kind, k, stride) = case;
            let (c_in, c_out) = (3, 4);
            let s = setup(&mut rng, case, 4, ts, c_in, DType::F64);
            let w = random_vec(&mut rng, k.pow(3) * c_in * c_out);
            let weight =
                Tensor::from_vec(w.clone(), (k.pow(3), c_in, c_out), &Device::Cpu).unwrap();
            let config = match kind {
                Kind::Submanifold => SparseConvConfig::submanifold(k),
                Kind::Strided => SparseConvConfig::strided(k, stride),
                Kind::Transposed => SparseConvConfig::transposed(k, stride),
            };
            let y = SparseConv3d::new(weight, config).unwrap().forward(&s.input).unwrap();
            let in_coords = s.input.coords().coords();
            let out_coords = y.coords().coords();
            // Output voxels follow SPEC §1.4 independently of the kernel map code.
            let expected_out = match kind {
                Kind::Submanifold => in_coords.clone(),
                Kind::Strided => floor_coords(&in_coords, (stride * ts) as i32),
                Kind::Transposed => s.plan.out_coords.coords(),
            };
            assert_eq!(out_coords, expected_out, "{case:?} ts {ts}");
            if let Kind::Transposed = kind {
                assert_eq!(y.tensor_stride(), s.input.tensor_stride() / stride);
            }
            let reference = dense_reference(
                &in_coords,
                &flat(s.input.features()),
                c_in,
                &out_coords,
                &w,
                c_out,
                k,
                s.offset_scale,
                matches!(kind, Kind::Transposed),
            );
            assert!(reference.iter().any(|v| *v != 0.0), "{case:?}: degenerate test input");
            assert_close(&flat(y.features()), &reference, 1e-12, &format!("{case:?} ts {ts}"));
        }
    }
}

/// `Σ out ⊙ r` through the fused op.
fn loss(x: &Tensor, w: &Tensor, plan: &ConvPlan, r: &Tensor) -> Tensor {
    (sparse_conv(x, w, &plan.map, plan.direction).unwrap() * r).unwrap().sum_all().unwrap()
}

#[test]
fn gradients_match_central_finite_differences_in_f64() {
    let mut rng = rng(12);
    let (c_in, c_out) = (2, 3);
    for &case in CASES {
        let k = case.1;
        let s = setup(&mut rng, case, 3, 1, c_in, DType::F64);
        let x = Var::from_tensor(s.input.features()).unwrap();
        let w = Var::from_tensor(&random_tensor(&mut rng, &[k.pow(3), c_in, c_out], DType::F64))
            .unwrap();
        let n_dst = s.plan.out_coords.len();
        let r = random_tensor(&mut rng, &[n_dst, c_out], DType::F64);
        let grads = loss(x.as_tensor(), w.as_tensor(), &s.plan, &r).backward().unwrap();
        let h = 1e-6;
        let fd = |t: &Tensor, perturb_x: bool| -> Vec<f64> {
            let base = flat(t);
            (0..base.len())
                .map(|i| {
                    let eval = |delta: f64| {
                        let mut v = base.clone();
                        v[i] += delta;
                        let p = Tensor::from_vec(v, t.shape(), &Device::Cpu).unwrap();
                        let l = if perturb_x {
                            loss(&p, w.as_tensor(), &s.plan, &r)
                        } else {
                            loss(x.as_tensor(), &p, &s.plan, &r)
                        };
                        l.to_scalar::<f64>().unwrap()
                    };
                    (eval(h) - eval(-h)) / (2.0 * h)
                })
                .collect()
        };
        let dx = flat(grads.get(x.as_tensor()).unwrap());
        let dw = flat(grads.get(w.as_tensor()).unwrap());
        assert_close(&dx, &fd(x.as_tensor(), true), 1e-7, &format!("{case:?} dX"));
        assert_close(&dw, &fd(w.as_tensor(), false), 1e-7, &format!("{case:?} dW"));
    }
}

/// Forward and both gradients of the fused op and of the slow reference, via autograd.
fn fast_and_slow(s: &Setup, w: &Tensor, r: &Tensor) -> [(Vec<f64>, Vec<f64>); 3] {
    let run = |slow: bool| {
        let x = Var::from_tensor(s.input.features()).unwrap();
        let wv = Var::from_tensor(w).unwrap();
        let y = if slow {
            sparse_conv_slow(x.as_tensor(), wv.as_tensor(), &s.plan.map, s.plan.direction)
        } else {
            sparse_conv(x.as_tensor(), wv.as_tensor(), &s.plan.map, s.plan.direction)
        }
        .unwrap();
        let g = (&y * r).unwrap().sum_all().unwrap().backward().unwrap();
        (flat(&y), flat(g.get(x.as_tensor()).unwrap()), flat(g.get(wv.as_tensor()).unwrap()))
    };
    let (fast, slow) = (run(false), run(true));
    [(fast.0, slow.0), (fast.1, slow.1), (fast.2, slow.2)]
}

#[test]
fn fused_op_matches_the_slow_candle_reference_in_f32_and_f64() {
    let mut rng = rng(13);
    for &case in CASES {
        // 8 and 40 output channels: the fused f32 kernel's partial and whole 16-column panels
        // (on CPUs where the op picks it; the kernel's own tests cover the rest).
        for (dtype, tol, (c_in, c_out)) in
            [(DType::F64, 1e-12, (16, 8)), (DType::F32, 1e-5, (16, 8)), (DType::F32, 1e-5, (7, 40))]
        {
            let s = setup(&mut rng, case, 7, 1, c_in, dtype);
            let w = random_tensor(&mut rng, &[case.1.pow(3), c_in, c_out], dtype);
            let r = random_tensor(&mut rng, &[s.plan.out_coords.len(), c_out], dtype);
            for ((fast, slow), what) in fast_and_slow(&s, &w, &r).iter().zip(["out", "dX", "dW"]) {
                assert_close(fast, slow, tol, &format!("{case:?} {dtype:?} {what}"));
            }
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let mut rng = rng(14);
    let s = setup(&mut rng, (Kind::Submanifold, 3, 1), 12, 1, 32, DType::F32);
    let w = random_tensor(&mut rng, &[27, 32, 32], DType::F32);
    let r = random_tensor(&mut rng, &[s.plan.out_coords.len(), 32], DType::F32);
    let in_pool = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let x = Var::from_tensor(s.input.features()).unwrap();
            let wv = Var::from_tensor(&w).unwrap();
            let y =
                sparse_conv(x.as_tensor(), wv.as_tensor(), &s.plan.map, s.plan.direction).unwrap();
            let g = (&y * &r).unwrap().sum_all().unwrap().backward().unwrap();
            [flat(&y), flat(g.get(x.as_tensor()).unwrap()), flat(g.get(wv.as_tensor()).unwrap())]
        })
    };
    assert!(s.input.len() > 2000, "needs several row blocks");
    assert_eq!(in_pool(1), in_pool(2));
    assert_eq!(in_pool(2), in_pool(3));
}

#[test]
fn one_voxel_sees_only_the_centre_tap() {
    let x = SparseTensor::new(
        &[VoxelCoord::new(0, -7, 3, -1)],
        Tensor::new(&[[1.0f64, 2.0]], &Device::Cpu).unwrap(),
    )
    .unwrap();
    let w = Tensor::arange(0.0f64, 27.0 * 2.0, &Device::Cpu).unwrap().reshape((27, 2, 1)).unwrap();
    let y = SparseConv3d::new(w, SparseConvConfig::submanifold(3)).unwrap().forward(&x).unwrap();
    // Centre tap 13: weights (26, 27) → 1·26 + 2·27.
    assert_eq!(flat(y.features()), vec![80.0]);
    let w2 = Tensor::ones((27, 2, 3), DType::F64, &Device::Cpu).unwrap();
    let down = SparseConv3d::new(w2, SparseConvConfig::strided(3, 2)).unwrap().forward(&x).unwrap();
    assert_eq!(down.coords().coords(), vec![VoxelCoord::new(0, -8, 2, -2)]);
    // Voxel −7 sits at offset +1 of −8 along x, etc.: one tap, both channels.
    assert_eq!(flat(down.features()), vec![3.0, 3.0, 3.0]);
}

#[test]
fn empty_input_gives_empty_output_and_zero_gradients() {
    let x =
        SparseTensor::new(&[], Tensor::zeros((0, 4), DType::F32, &Device::Cpu).unwrap()).unwrap();
    assert!(x.is_empty());
    for config in [
        SparseConvConfig::submanifold(3),
        SparseConvConfig::strided(2, 2),
        SparseConvConfig::transposed(3, 1),
    ] {
        let plan = plan_conv(&x, config).unwrap();
        let xv = Var::from_tensor(x.features()).unwrap();
        let w = Var::ones((config.kernel_size.pow(3), 4, 5), DType::F32, &Device::Cpu).unwrap();
        let y = sparse_conv(xv.as_tensor(), w.as_tensor(), &plan.map, plan.direction).unwrap();
        assert_eq!(y.dims(), &[0, 5]);
        let g = y.sum_all().unwrap().backward().unwrap();
        assert_eq!(g.get(xv.as_tensor()).unwrap().dims(), &[0, 4]);
        assert!(flat(g.get(w.as_tensor()).unwrap()).iter().all(|v| *v == 0.0));
    }
}

#[test]
fn zero_channels_give_empty_features_and_zero_gradients_in_both_dtypes() {
    let mut rng = rng(21);
    for dtype in [DType::F32, DType::F64] {
        for (c_in, c_out) in [(0, 3), (3, 0), (0, 0)] {
            let s = setup(&mut rng, (Kind::Submanifold, 3, 1), 6, 1, c_in, dtype);
            let xv = Var::from_tensor(s.input.features()).unwrap();
            let w = Var::zeros((27, c_in, c_out), dtype, &Device::Cpu).unwrap();
            let y =
                sparse_conv(xv.as_tensor(), w.as_tensor(), &s.plan.map, s.plan.direction).unwrap();
            assert_eq!(y.dims(), &[s.plan.out_coords.len(), c_out], "{dtype:?} {c_in}→{c_out}");
            let g = y.sum_all().unwrap().backward().unwrap();
            let dx = flat(g.get(xv.as_tensor()).unwrap());
            assert_eq!(dx.len(), s.input.len() * c_in);
            assert!(dx.iter().all(|v| *v == 0.0), "{dtype:?} {c_in}→{c_out}");
        }
    }
}

#[test]
fn duplicate_coordinates_and_bad_shapes_are_errors() {
    let c = VoxelCoord::new(0, -1, -2, -3);
    let feats = Tensor::zeros((2, 1), DType::F32, &Device::Cpu).unwrap();
    assert!(matches!(SparseTensor::new(&[c, c], feats), Err(Error::DuplicateCoordinate { .. })));
    let feats = Tensor::zeros((3, 1), DType::F32, &Device::Cpu).unwrap();
    let two = [c, VoxelCoord::new(0, 0, 0, 0)];
    assert!(matches!(SparseTensor::new(&two, feats), Err(Error::ShapeMismatch { .. })));
    let x =
        SparseTensor::new(&two, Tensor::zeros((2, 1), DType::F32, &Device::Cpu).unwrap()).unwrap();
    let plan = plan_conv(&x, SparseConvConfig::submanifold(3)).unwrap();
    let w = Tensor::zeros((8, 1, 1), DType::F32, &Device::Cpu).unwrap();
    assert!(matches!(
        sparse_conv(x.features(), &w, &plan.map, plan.direction),
        Err(Error::ShapeMismatch { .. })
    ));
    assert!(SparseConv3d::new(w, SparseConvConfig::submanifold(3)).is_err());
    // A transposed stride-2 convolution needs the finer set: none is cached at stride 1/2.
    assert!(plan_conv(&x, SparseConvConfig::transposed(3, 2)).is_err());
    let w64 = Tensor::zeros((27, 1, 1), DType::F64, &Device::Cpu).unwrap();
    assert!(sparse_conv(x.features(), &w64, &plan.map, plan.direction).is_err());
}

#[test]
fn layers_share_kernel_maps_through_the_input_cache() {
    let mut rng = rng(15);
    let voxels = random_voxels(&mut rng, 1, 5, 0.4, 1);
    let x = SparseTensor::new(&voxels, random_tensor(&mut rng, &[voxels.len(), 2], DType::F32))
        .unwrap();
    let vm = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let sub_a =
        msreg_sparse_conv::sparse_conv3d(2, 4, SparseConvConfig::submanifold(3), vb.pp("a"))
            .unwrap();
    let sub_b =
        msreg_sparse_conv::sparse_conv3d(4, 4, SparseConvConfig::submanifold(3), vb.pp("b"))
            .unwrap();
    let down = msreg_sparse_conv::sparse_conv3d(4, 4, SparseConvConfig::strided(3, 2), vb.pp("d"))
        .unwrap();
    let up = msreg_sparse_conv::sparse_conv3d(4, 4, SparseConvConfig::transposed(3, 2), vb.pp("u"))
        .unwrap();
    let y = sub_b.forward(&sub_a.forward(&x).unwrap()).unwrap();
    let coarse = down.forward(&y).unwrap();
    let back = up.forward(&coarse).unwrap();
    assert_eq!(back.coords().id(), x.coords().id());
    // One submanifold map and one strided map serve all four layers.
    assert_eq!(x.cache().num_maps(), 2);
    assert_eq!(vm.all_vars().len(), 4);
    assert_eq!(vb.get((27, 2, 4), "a.kernel").unwrap().dims(), &[27, 2, 4]);
}

#[test]
fn untracked_features_get_no_gradient_and_the_weight_still_does() {
    let mut rng = rng(16);
    let s = setup(&mut rng, (Kind::Submanifold, 3, 1), 4, 1, 2, DType::F64);
    let w = Var::from_tensor(&random_tensor(&mut rng, &[27, 2, 3], DType::F64)).unwrap();
    let y = sparse_conv(s.input.features(), w.as_tensor(), &s.plan.map, s.plan.direction).unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(s.input.features()).is_none());
    let slow = Var::from_tensor(w.as_tensor()).unwrap();
    let ys = sparse_conv_slow(s.input.features(), slow.as_tensor(), &s.plan.map, s.plan.direction)
        .unwrap();
    let gs = ys.sum_all().unwrap().backward().unwrap();
    assert_close(
        &flat(g.get(w.as_tensor()).unwrap()),
        &flat(gs.get(slow.as_tensor()).unwrap()),
        1e-12,
        "dW",
    );
}
