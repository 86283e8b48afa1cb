//! Checks of the feasibility study's claims about candle (0.11, then 0.9), kept as regression guards.
//!
//! 1. Parallel CPU element-wise / broadcast ops at 50k × 64 and 50k × 128: compared with a
//!    plain Rust loop, several times, in child processes with `CANDLE_NUM_THREADS=1` and `=2`
//!    (the thread count of candle's element-wise pool is fixed at first use, so each setting
//!    needs its own process).
//! 2. `scatter_add`'s backward pass, against the analytic gradient and against `index_add`.

use std::process::Command;

use candle_core::{DType, Device, Tensor, Var};

use crate::common::{flat, random_tensor, rng};

const CHILD_ENV: &str = "MSREG_ELEMWISE_CHILD";

/// One mismatch report per op, empty if every op agreed with the loop in every repeat.
fn elementwise_mismatches(n: usize, c: usize, repeats: usize) -> Vec<String> {
    let mut rng = rng(31);
    let a = random_tensor(&mut rng, &[n, c], DType::F32);
    let row = random_tensor(&mut rng, &[1, c], DType::F32);
    let col = (random_tensor(&mut rng, &[n, 1], DType::F32).abs().unwrap() + 0.5).unwrap();
    let (av, rv, cv) = (
        a.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        row.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        col.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
    );
    type Loop<'a> = Box<dyn Fn(usize, usize) -> f32 + 'a>;
    let e = |i: usize, j: usize| av[i * c + j];
    let cases: Vec<(&str, Tensor, Loop<'_>)> = vec![
        ("broadcast_add row", a.broadcast_add(&row).unwrap(), Box::new(|i, j| e(i, j) + rv[j])),
        ("broadcast_sub row", a.broadcast_sub(&row).unwrap(), Box::new(|i, j| e(i, j) - rv[j])),
        ("broadcast_mul col", a.broadcast_mul(&col).unwrap(), Box::new(|i, j| e(i, j) * cv[i])),
        ("broadcast_div col", a.broadcast_div(&col).unwrap(), Box::new(|i, j| e(i, j) / cv[i])),
        (
            "(a + row) * col, relu",
            a.broadcast_add(&row).unwrap().broadcast_mul(&col).unwrap().relu().unwrap(),
            Box::new(|i, j| ((e(i, j) + rv[j]) * cv[i]).max(0.0)),
        ),
        (
            "a * a - a",
            ((&a * &a).unwrap() - &a).unwrap(),
            Box::new(|i, j| e(i, j) * e(i, j) - e(i, j)),
        ),
        ("affine 2a + 1", a.affine(2.0, 1.0).unwrap(), Box::new(|i, j| e(i, j) * 2.0 + 1.0)),
        ("exp", a.exp().unwrap(), Box::new(|i, j| e(i, j).exp())),
    ];
    let mut bad = vec![];
    for (name, first, reference) in &cases {
        for rep in 0..repeats {
            // Recompute each repeat: the race, if any, is in the op, not in the result.
            let t = if rep == 0 { first.clone() } else { recompute(name, &a, &row, &col) };
            let got = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let wrong = (0..n * c).filter(|&k| {
                let want = reference(k / c, k % c);
                got[k].to_bits() != want.to_bits()
                    && (got[k] - want).abs() > 1e-6 * want.abs().max(1.0)
            });
            let count = wrong.count();
            if count > 0 {
                bad.push(format!("{name} {n}x{c} repeat {rep}: {count} wrong elements"));
            }
        }
    }
    // Reductions: compare with f64 loops.
    for rep in 0..repeats {
        let s0 = flat(&a.broadcast_add(&row).unwrap().sum_keepdim(0).unwrap());
        let s1 = flat(&a.broadcast_mul(&col).unwrap().sum_keepdim(1).unwrap());
        let w0: Vec<f64> =
            (0..c).map(|j| (0..n).map(|i| f64::from(e(i, j) + rv[j])).sum()).collect();
        let w1: Vec<f64> =
            (0..n).map(|i| (0..c).map(|j| f64::from(e(i, j) * cv[i])).sum()).collect();
        let off = |g: &[f64], w: &[f64]| {
            g.iter().zip(w).filter(|(x, y)| (*x - *y).abs() > 1e-3 * y.abs().max(1.0)).count()
        };
        let (b0, b1) = (off(&s0, &w0), off(&s1, &w1));
        if b0 + b1 > 0 {
            bad.push(format!(
                "sum_keepdim {n}x{c} repeat {rep}: {b0} column / {b1} row sums wrong"
            ));
        }
    }
    bad
}

fn recompute(name: &str, a: &Tensor, row: &Tensor, col: &Tensor) -> Tensor {
    match name {
        "broadcast_add row" => a.broadcast_add(row),
        "broadcast_sub row" => a.broadcast_sub(row),
        "broadcast_mul col" => a.broadcast_mul(col),
        "broadcast_div col" => a.broadcast_div(col),
        "(a + row) * col, relu" => {
            a.broadcast_add(row).and_then(|t| t.broadcast_mul(col)).and_then(|t| t.relu())
        }
        "a * a - a" => (a * a).and_then(|t| t - a),
        "affine 2a + 1" => a.affine(2.0, 1.0),
        _ => a.exp(),
    }
    .unwrap()
}

/// The body of the child processes; a no-op unless started by the test below.
#[test]
fn elementwise_child() {
    if std::env::var_os(CHILD_ENV).is_none() {
        return;
    }
    let mut bad = elementwise_mismatches(50_000, 64, 4);
    bad.extend(elementwise_mismatches(50_000, 128, 4));
    bad.extend(elementwise_mismatches(51_234, 96, 2));
    // The same ops issued concurrently from a 2-thread rayon pool (as a model running
    // branches in parallel would): the element-wise pool must serialise its callers.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let concurrent: Vec<Vec<String>> = pool.install(|| {
        use rayon::prelude::*;
        (0..4).into_par_iter().map(|_| elementwise_mismatches(50_000, 64, 1)).collect()
    });
    bad.extend(concurrent.into_iter().flatten());
    println!("candle num threads {}", candle_core::utils::get_num_threads());
    for b in &bad {
        println!("MISMATCH {b}");
    }
    assert!(bad.is_empty(), "{} mismatching ops", bad.len());
}

fn run_child(threads: &str) -> (bool, String) {
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe)
        .args(["candle_findings::elementwise_child", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, "1")
        .env("CANDLE_NUM_THREADS", threads)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Regression guard for the feasibility study's "wrong, run-to-run different element-wise
/// results at 50k × 64 / 128 with several threads". On candle 0.11.1 and 0.9.2 here this passes at 1
/// and 2 threads (see docs/sparse-conv.md); if a candle upgrade brings the bug
/// back, this fails and our code must keep the heavy element-wise work in our own kernels
/// (it already does: conv and BatchNorm never call candle's element-wise path).
#[test]
fn candle_parallel_elementwise_agrees_with_a_plain_loop_at_1_and_2_threads() {
    for threads in ["1", "2"] {
        let (ok, stdout) = run_child(threads);
        assert!(stdout.contains("candle num threads"), "child did not run: {stdout}");
        assert!(ok, "candle element-wise ops wrong with CANDLE_NUM_THREADS={threads}:\n{stdout}");
    }
}

/// `out = init.scatter_add(idx, src, 0)`: the analytic gradient is `d init = g` and
/// `d src = g.gather(idx)`. candle 0.11.1's backward builds the init gradient as
/// `g · mask` with `mask = ones(init).scatter(idx, zeros(init))`, the rule for `scatter`
/// (which overwrites), so (a) it fails outright when `src` is smaller than `init`, and
/// (b) with equal shapes it zeroes the init gradient where `src` was added. `index_add`
/// (what our slow reference uses) is right. If this test starts failing, candle fixed it:
/// update docs/sparse-conv.md.
#[test]
fn scatter_add_backward_is_wrong_and_index_add_is_right() {
    let dev = Device::Cpu;
    let mut rng = rng(32);
    let loss_grads = |init: &Var, src: &Var, idx: &Tensor, g: &Tensor| {
        let out = init.as_tensor().scatter_add(idx, src.as_tensor(), 0).unwrap();
        (&out * g).unwrap().sum_all().unwrap().backward()
    };
    // (a) src (2 × 3) into init (6 × 3): the backward pass errors.
    let init = Var::from_tensor(&random_tensor(&mut rng, &[6, 3], DType::F64)).unwrap();
    let src = Var::from_tensor(&random_tensor(&mut rng, &[2, 3], DType::F64)).unwrap();
    let idx = Tensor::new(&[[4u32, 0, 5], [1, 1, 2]], &dev).unwrap();
    let g = random_tensor(&mut rng, &[6, 3], DType::F64);
    let err = loss_grads(&init, &src, &idx, &g).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("shape mismatch"), "expected the known shape error, got {err:?}");
    // (b) equal shapes: the gradient of init is masked at the 5 scattered positions.
    let init3 = Var::from_tensor(&random_tensor(&mut rng, &[3, 3], DType::F64)).unwrap();
    let src3 = Var::from_tensor(&random_tensor(&mut rng, &[3, 3], DType::F64)).unwrap();
    let idx3 = Tensor::new(&[[2u32, 0, 1], [1, 1, 1], [2, 0, 1]], &dev).unwrap();
    let g3 = random_tensor(&mut rng, &[3, 3], DType::F64);
    let grads = loss_grads(&init3, &src3, &idx3, &g3).unwrap();
    let d_src = flat(grads.get(src3.as_tensor()).unwrap());
    assert_eq!(d_src, flat(&g3.gather(&idx3, 0).unwrap()), "src gradient is right");
    let d_init = flat(grads.get(init3.as_tensor()).unwrap());
    let wrong = d_init.iter().zip(flat(&g3)).filter(|(a, b)| **a != *b).count();
    assert_eq!(
        wrong, 5,
        "init gradient: expected the known bug (candle 0.9.2 and 0.11.1) at 5 entries"
    );
    // index_add with a shorter src: right.
    let rows = Tensor::new(&[4u32, 1], &dev).unwrap();
    let out2 = init.as_tensor().index_add(&rows, src.as_tensor(), 0).unwrap();
    let g2 = (&out2 * &g).unwrap().sum_all().unwrap().backward().unwrap();
    assert_eq!(flat(g2.get(init.as_tensor()).unwrap()), flat(&g), "index_add init gradient");
    let want_src = flat(&g.index_select(&rows, 0).unwrap());
    assert_eq!(flat(g2.get(src.as_tensor()).unwrap()), want_src, "index_add src gradient");
}
