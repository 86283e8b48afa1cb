"""Shared pieces of the sparse-convolution peers: voxel loading, the 3x3x3 kernel map, timing.

Voxel files are what `msreg_sparse_conv::bench::voxels_to_text` writes: one voxel per line,
`batch x y z` as integers, so both sides of `cargo xtask bench sparse-conv` run on the very same
set. Every script prints one JSON object with the keys of `msreg_sparse_conv::bench::BenchReport`.
"""

import statistics
import time

import numpy as np
import torch


def load_voxels(path):
    v = np.loadtxt(path, dtype=np.int64, ndmin=2)
    if v.shape[1] != 4:
        raise SystemExit(f"{path}: expected 4 integer columns (batch x y z), got {v.shape[1]}")
    if len(np.unique(v, axis=0)) != len(v):
        raise SystemExit(f"{path}: duplicate voxels")
    return v


def _keys(v):
    # Same packing idea as ours: batch | x | y | z, 16 bits each after a shift to >= 0.
    b, x, y, z = (v[:, i] for i in range(4))
    return (((b << 16 | x) << 16 | y) << 16) | z


def offsets_3x3x3():
    """x fastest, then y, then z (SPEC 1.4): flat index ((z+1)*3 + (y+1))*3 + (x+1)."""
    return [(x, y, z) for z in (-1, 0, 1) for y in (-1, 0, 1) for x in (-1, 0, 1)]


def kernel_map(voxels):
    """Per offset d: (in_rows, out_rows) with voxel[in] == voxel[out] + d (torch int64)."""
    v = voxels - np.concatenate([[0], voxels[:, 1:].min(axis=0) - 1])
    keys = torch.from_numpy(_keys(v))
    order = torch.argsort(keys)
    sorted_keys = keys[order]
    out = []
    for dx, dy, dz in offsets_3x3x3():
        shifted = v + np.array([0, dx, dy, dz])
        q = torch.from_numpy(_keys(shifted))
        pos = torch.searchsorted(sorted_keys, q).clamp(max=len(keys) - 1)
        hit = sorted_keys[pos] == q
        out_rows = torch.nonzero(hit).flatten()
        in_rows = order[pos[hit]]
        out.append((in_rows, out_rows))
    return out


def median_ms(fn, repeats):
    fn()
    times = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def dense_gemm_gflops(repeats):
    a = torch.full((2048, 2048), 0.5)
    b = torch.full((2048, 2048), 0.25)
    ms = median_ms(lambda: a @ b, min(repeats, 3))
    return 2 * 2048**3 / (ms * 1e6)


def case_entry(scene, voxels, pairs, c, fwd_ms, fwd_bwd_ms, kmap_ms, dense):
    gflops = 2 * pairs * c * c / (fwd_ms * 1e6)
    return {
        "scene": scene,
        "voxels": int(voxels),
        "pairs": int(pairs),
        "cin": c,
        "cout": c,
        "fwd_ms": fwd_ms,
        "fwd_bwd_ms": fwd_bwd_ms,
        "kmap_ms": kmap_ms,
        "gflops_fwd": gflops,
        "frac_of_dense_gemm": gflops / dense,
    }
