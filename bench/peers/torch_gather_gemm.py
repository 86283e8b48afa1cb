"""PyTorch gather-GEMM-scatter peer of `cargo xtask bench sparse-conv`.

A 3x3x3 submanifold convolution written the way Python engines do it on CPU: per kernel
offset, gather the input rows, multiply by W[k], index_add into the output. Autograd gives the
backward pass. The kernel map is built once (searchsorted over sorted keys) and reused.

    python3 bench/peers/torch_gather_gemm.py --voxels scene.txt --name synthetic --threads 1
"""

import argparse
import json

import torch

from sparse_conv_common import case_entry, dense_gemm_gflops, kernel_map, load_voxels, median_ms


def conv(x, w, kmap, n_out):
    out = x.new_zeros((n_out, w.shape[2]))
    for k, (i, o) in enumerate(kmap):
        if len(i):
            out = out.index_add(0, o, x.index_select(0, i) @ w[k])
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxels", action="append", required=True, help="voxel file; repeatable")
    ap.add_argument("--name", action="append", help="scene name per --voxels")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--channels", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    dense = dense_gemm_gflops(args.repeats)
    names = args.name or [f"scene{i}" for i in range(len(args.voxels))]
    cases = []
    for name, path in zip(names, args.voxels):
        voxels = load_voxels(path)
        n = len(voxels)
        kmap_ms = median_ms(lambda: kernel_map(voxels), args.repeats)
        kmap = kernel_map(voxels)
        pairs = sum(len(i) for i, _ in kmap)
        for c in args.channels:
            x = torch.rand(n, c) - 0.5
            w = torch.rand(27, c, c) - 0.5
            with torch.no_grad():
                fwd_ms = median_ms(lambda: conv(x, w, kmap, n), args.repeats)
            xg = x.clone().requires_grad_(True)
            wg = w.clone().requires_grad_(True)

            def fwd_bwd():
                xg.grad = None
                wg.grad = None
                conv(xg, wg, kmap, n).sum().backward()

            fwd_bwd_ms = median_ms(fwd_bwd, args.repeats)
            cases.append(case_entry(name, n, pairs, c, fwd_ms, fwd_bwd_ms, kmap_ms, dense))
    print(json.dumps({"engine": "torch-gather-gemm-scatter", "threads": args.threads,
                      "dense_gemm_gflops": dense, "cases": cases}))


if __name__ == "__main__":
    main()
