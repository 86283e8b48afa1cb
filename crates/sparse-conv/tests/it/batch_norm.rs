//! The fused BatchNorm+ReLU against the candle-op reference, finite differences and
//! PyTorch's running-statistics rule.

use candle_core::{DType, Device, Tensor, Var};

use msreg_sparse_conv::{
    BatchNormConfig, SparseBatchNorm, SparseTensor, StatsSource, VoxelCoord, batch_norm_relu,
    batch_norm_relu_slow, batch_stats,
};

use crate::common::{assert_close, flat, random_tensor, rng};

/// Output and the gradients of `Σ y ⊙ r` w.r.t. x, gamma, beta.
fn run(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    r: &Tensor,
    relu: bool,
    slow: bool,
) -> [Vec<f64>; 4] {
    let (xv, gv, bv) = (
        Var::from_tensor(x).unwrap(),
        Var::from_tensor(gamma).unwrap(),
        Var::from_tensor(beta).unwrap(),
    );
    let y = if slow {
        batch_norm_relu_slow(xv.as_tensor(), gv.as_tensor(), bv.as_tensor(), 1e-5, relu).unwrap()
    } else {
        let (mean, var) = batch_stats(x).unwrap();
        batch_norm_relu(
            xv.as_tensor(),
            gv.as_tensor(),
            bv.as_tensor(),
            (&mean, &var),
            1e-5,
            relu,
            StatsSource::Batch,
        )
        .unwrap()
    };
    let g = (&y * r).unwrap().sum_all().unwrap().backward().unwrap();
    [
        flat(&y),
        flat(g.get(xv.as_tensor()).unwrap()),
        flat(g.get(gv.as_tensor()).unwrap()),
        flat(g.get(bv.as_tensor()).unwrap()),
    ]
}

#[test]
fn fused_batch_norm_matches_the_candle_reference_with_and_without_relu() {
    let mut rng = rng(21);
    for (dtype, tol) in [(DType::F64, 1e-10), (DType::F32, 1e-5)] {
        for relu in [true, false] {
            let (n, c) = (3000, 24);
            // An offset and scale per channel, as conv outputs have.
            let x = ((random_tensor(&mut rng, &[n, c], dtype) * 3.0).unwrap() + 0.7).unwrap();
            let gamma = random_tensor(&mut rng, &[c], dtype);
            let beta = random_tensor(&mut rng, &[c], dtype);
            let r = random_tensor(&mut rng, &[n, c], dtype);
            let fast = run(&x, &gamma, &beta, &r, relu, false);
            let slow = run(&x, &gamma, &beta, &r, relu, true);
            for ((f, s), what) in fast.iter().zip(&slow).zip(["y", "dx", "dgamma", "dbeta"]) {
                assert_close(f, s, tol, &format!("{dtype:?} relu={relu} {what}"));
            }
        }
    }
}

#[test]
fn batch_norm_gradients_match_finite_differences_in_f64() {
    let mut rng = rng(22);
    let (n, c) = (9, 3);
    let x = random_tensor(&mut rng, &[n, c], DType::F64);
    let gamma = random_tensor(&mut rng, &[c], DType::F64);
    let beta = random_tensor(&mut rng, &[c], DType::F64);
    let r = random_tensor(&mut rng, &[n, c], DType::F64);
    let loss = |x: &Tensor, g: &Tensor, b: &Tensor| -> f64 {
        let (mean, var) = batch_stats(x).unwrap();
        let y = batch_norm_relu(x, g, b, (&mean, &var), 1e-5, true, StatsSource::Batch).unwrap();
        (y * &r).unwrap().sum_all().unwrap().to_scalar::<f64>().unwrap()
    };
    let [_, dx, dg, db] = run(&x, &gamma, &beta, &r, true, false);
    let h = 1e-6;
    let fd = |t: &Tensor, which: usize| -> Vec<f64> {
        let base = flat(t);
        (0..base.len())
            .map(|i| {
                let eval = |d: f64| {
                    let mut v = base.clone();
                    v[i] += d;
                    let p = Tensor::from_vec(v, t.shape(), &Device::Cpu).unwrap();
                    match which {
                        0 => loss(&p, &gamma, &beta),
                        1 => loss(&x, &p, &beta),
                        _ => loss(&x, &gamma, &p),
                    }
                };
                (eval(h) - eval(-h)) / (2.0 * h)
            })
            .collect()
    };
    assert_close(&dx, &fd(&x, 0), 1e-6, "dx");
    assert_close(&dg, &fd(&gamma, 1), 1e-6, "dgamma");
    assert_close(&db, &fd(&beta, 2), 1e-6, "dbeta");
}

fn layer(c: usize) -> SparseBatchNorm {
    let ones = Tensor::ones(c, DType::F32, &Device::Cpu).unwrap();
    let zeros = Tensor::zeros(c, DType::F32, &Device::Cpu).unwrap();
    SparseBatchNorm::new(ones.clone(), zeros.clone(), zeros, ones, BatchNormConfig::pytorch(false))
        .unwrap()
}

#[test]
fn training_updates_running_stats_like_pytorch_and_eval_uses_them() {
    let coords: Vec<VoxelCoord> = (0..4).map(|i| VoxelCoord::new(0, i, 0, 0)).collect();
    let feats = Tensor::new(&[[1.0f32, 10.0], [2.0, 10.0], [3.0, 20.0], [4.0, 20.0]], &Device::Cpu)
        .unwrap();
    let x = SparseTensor::new(&coords, feats).unwrap();
    let bn = layer(2);
    let y = bn.forward_t(&x, true).unwrap();
    // Batch mean (2.5, 15), unbiased variance (5/3, 100/3); momentum 0.1 from (0, 1).
    assert_close(&flat(bn.running_mean()), &[0.25, 1.5], 1e-6, "running mean");
    assert_close(
        &flat(bn.running_var()),
        &[0.9 + 0.1 * 5.0 / 3.0, 0.9 + 10.0 / 3.0],
        1e-6,
        "running var",
    );
    // Training output uses the biased batch variance (1.25, 25).
    let y0 = flat(y.features());
    assert!((y0[0] - (1.0 - 2.5) / (1.25f64 + 1e-5).sqrt()).abs() < 1e-5);
    let e = bn.forward_t(&x, false).unwrap();
    let want = (1.0 - 0.25) / (0.9 + 0.5 / 3.0 + 1e-5f64).sqrt();
    assert!((flat(e.features())[0] - want).abs() < 1e-5);
}

#[test]
fn eval_mode_gradient_treats_statistics_as_constants() {
    let mut rng = rng(23);
    let x = random_tensor(&mut rng, &[50, 4], DType::F64);
    let g = random_tensor(&mut rng, &[4], DType::F64);
    let b = random_tensor(&mut rng, &[4], DType::F64);
    let (mean, var) = (vec![0.1, -0.2, 0.3, 0.0], vec![0.5, 1.5, 2.0, 1.0]);
    let xv = Var::from_tensor(&x).unwrap();
    let y = batch_norm_relu(xv.as_tensor(), &g, &b, (&mean, &var), 1e-5, false, StatsSource::Fixed)
        .unwrap();
    let grads = y.sum_all().unwrap().backward().unwrap();
    let dx = flat(grads.get(xv.as_tensor()).unwrap());
    let gv = flat(&g);
    for (i, d) in dx.iter().enumerate() {
        let ch = i % 4;
        assert!((d - gv[ch] / (var[ch] + 1e-5).sqrt()).abs() < 1e-12);
    }
}

#[test]
fn training_on_fewer_than_two_voxels_is_an_error() {
    let x = SparseTensor::new(
        &[VoxelCoord::new(0, 0, 0, 0)],
        Tensor::ones((1, 2), DType::F32, &Device::Cpu).unwrap(),
    )
    .unwrap();
    assert!(layer(2).forward_t(&x, true).is_err());
    assert!(layer(2).forward_t(&x, false).is_ok());
}

#[test]
fn var_builder_constructor_uses_pytorch_names_and_initial_values() {
    let vm = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let bn = msreg_sparse_conv::sparse_batch_norm(3, BatchNormConfig::pytorch(true), vb.pp("bn"))
        .unwrap();
    let mut names: Vec<String> = vm.data().lock().unwrap().keys().cloned().collect();
    names.sort();
    assert_eq!(names, ["bn.bias", "bn.running_mean", "bn.running_var", "bn.weight"]);
    assert_eq!(flat(bn.running_var()), vec![1.0; 3]);
    assert_eq!(flat(bn.running_mean()), vec![0.0; 3]);
    assert!(bn.config().relu);
}
