"""spconv peer of `cargo xtask bench sparse-conv`: `SubMConv3d(c, c, 3, bias=False)` on CPU.

Run it with ONE thread: spconv 2.3.8's CPU path computes wrong results with 2 threads (upstream
issue #679, a scatter-add race). The script refuses --threads > 1 unless --allow-wrong is given,
and checks its output against a gather-GEMM-scatter reference before timing.

The kernel map is cached the way a network reuses it: the timed calls run on a tensor that
already carries the indice pairs under the layer's indice_key. `kmap_ms` is the time of a call
on a fresh tensor (pairs built) minus the cached forward time.

    pip install spconv torch    # CPU build
    OMP_NUM_THREADS=1 python3 bench/peers/spconv_subm.py --voxels scene.txt --name synthetic
"""

import argparse
import json

import numpy as np
import torch
import spconv.pytorch as spconv
import spconv.pytorch.cppcore as spconv_cppcore
import spconv.pytorch.ops as spconv_ops

if not torch.cuda.is_available():
    # spconv 2.3.8's backward asks torch for the current CUDA stream even on CPU tensors,
    # which fails without a driver; the CPU kernels ignore the stream, so hand them 0.
    spconv_cppcore.get_current_stream = lambda: 0
    spconv_ops.get_current_stream = lambda: 0

from sparse_conv_common import case_entry, dense_gemm_gflops, kernel_map, load_voxels, median_ms


def reference(x, w, voxels):
    out = torch.zeros(len(voxels), w.shape[-1])
    for k, (i, o) in enumerate(kernel_map(voxels)):
        out.index_add_(0, o, x[i] @ w[k])
    return out


def candidate_weights(weight, c):
    """(27, cin, cout) views of spconv's 5-D weight in our x-fastest offset order."""
    w = weight.detach()
    if w.dim() != 5:
        return []
    if tuple(w.shape[1:4]) == (3, 3, 3):  # (out, k0, k1, k2, in), spconv 2.x default
        bases = [w.permute(3, 2, 1, 4, 0), w.permute(3, 2, 1, 0, 4)]
    elif tuple(w.shape[:3]) == (3, 3, 3):  # (k0, k1, k2, in, out), spconv 1.x
        bases = [w.permute(2, 1, 0, 3, 4), w.permute(2, 1, 0, 4, 3)]
    else:
        return []
    out = []
    for b in bases:
        b = b.reshape(27, c, c)
        out += [b, b.flip(0)]  # flip(0): the offset -d has flat index 26 - idx(d)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxels", action="append", required=True)
    ap.add_argument("--name", action="append")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--channels", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--allow-wrong", action="store_true", help="permit >1 thread (issue #679)")
    args = ap.parse_args()
    if args.threads > 1 and not args.allow_wrong:
        raise SystemExit("spconv CPU is wrong with >1 thread (spconv issue #679); use --threads 1")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    dense = dense_gemm_gflops(args.repeats)
    names = args.name or [f"scene{i}" for i in range(len(args.voxels))]
    cases = []
    for name, path in zip(names, args.voxels):
        voxels = load_voxels(path)
        n = len(voxels)
        shifted = voxels.copy()
        shifted[:, 1:] -= shifted[:, 1:].min(axis=0)
        indices = torch.from_numpy(shifted.astype(np.int32))
        shape = (shifted[:, 1:].max(axis=0) + 1).tolist()
        batch = int(shifted[:, 0].max()) + 1
        pairs = sum(len(i) for i, _ in kernel_map(voxels))
        for c in args.channels:
            conv = spconv.SubMConv3d(c, c, 3, bias=False, indice_key="subm0")
            feats = torch.rand(n, c) - 0.5
            fresh = lambda f: spconv.SparseConvTensor(f, indices, shape, batch)
            with torch.no_grad():
                cached = conv(fresh(feats)).replace_feature(feats)
                y = conv(cached).features
                # Correctness gate: spconv's weight layout and offset orientation vary between
                # versions, so accept the result if it matches the reference for any of them.
                if not any(torch.allclose(reference(feats, wk, voxels), y, atol=1e-3, rtol=1e-4)
                           for wk in candidate_weights(conv.weight, c)):
                    raise SystemExit("spconv result does not match the reference (threads? layout?)")
                fwd_ms = median_ms(lambda: conv(cached), args.repeats)
                first_ms = median_ms(lambda: conv(fresh(feats)), args.repeats)
            fg = feats.clone().requires_grad_(True)

            def fwd_bwd():
                fg.grad = None
                conv.weight.grad = None
                conv(cached.replace_feature(fg)).features.sum().backward()

            fwd_bwd_ms = median_ms(fwd_bwd, args.repeats)
            kmap_ms = max(first_ms - fwd_ms, 0.0)
            cases.append(case_entry(name, n, pairs, c, fwd_ms, fwd_bwd_ms, kmap_ms, dense))
    print(json.dumps({"engine": "spconv-2.x-SubMConv3d", "threads": args.threads,
                      "dense_gemm_gflops": dense, "cases": cases}))


if __name__ == "__main__":
    main()
