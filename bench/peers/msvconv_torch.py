"""PyTorch + spconv peer of `cargo xtask bench model`: the same MS-SVConv network on CPU.

The network follows ../shared/SPEC.md §1 layer for layer (5^3 input conv, ResBlocks with the
projection shortcut and no ReLU after the sum, stride-2 convs, inverse convs on the encoder's
indices, skip concatenations, the stride-1 decoder ResBlock, per-point post-MLP, fusion MLP,
L2 normalisations) with spconv 2.x layers. spconv's strided conv makes its own output set
(every reachable stride-2 cell), slightly larger than torchsparse v1.2's `floor(c/2s)·2s` set
that msreg implements; the voxel counts of both are printed.

Inputs are the files `cargo xtask bench model` writes, so both sides see the same points:
`cloud.xyz` (the fragment) and `pair{k}_src.xyz`, `pair{k}_tgt.xyz`, `pair{k}_pos.txt`.
Run it with ONE thread: spconv 2.3.8's CPU path is wrong with 2 threads (spconv issue #679).

    OMP_NUM_THREADS=1 python3 bench/peers/msvconv_torch.py --dir target/bench-model \
        --case forward --width 1.0 --grids 0.02 0.04 0.08
"""

import argparse
import json
import resource
import statistics
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import spconv.pytorch as spconv
import spconv.pytorch.cppcore as spconv_cppcore
import spconv.pytorch.ops as spconv_ops

if not torch.cuda.is_available():
    # spconv 2.3.8's backward asks torch for the current CUDA stream even on CPU tensors.
    spconv_cppcore.get_current_stream = lambda: 0
    spconv_ops.get_current_stream = lambda: 0


def conv(cin, cout, k, stride, transposed, ts):
    if stride == 1:
        return spconv.SubMConv3d(cin, cout, k, bias=False, indice_key=f"subm{ts}_{k}")
    if transposed:
        return spconv.SparseInverseConv3d(cin, cout, k, bias=False, indice_key=f"down{ts // 2}")
    return spconv.SparseConv3d(cin, cout, k, stride=stride, padding=k // 2, bias=False,
                               indice_key=f"down{ts}")


class ConvBn(nn.Module):
    def __init__(self, cin, cout, k, stride, transposed, ts, relu):
        super().__init__()
        self.conv = conv(cin, cout, k, stride, transposed, ts)
        self.bn = nn.BatchNorm1d(cout)
        self.relu = relu

    def forward(self, x):
        x = self.conv(x)
        y = self.bn(x.features)
        return x.replace_feature(F.relu(y) if self.relu else y)


class ResBlock(nn.Module):
    def __init__(self, cin, cout, ts):
        super().__init__()
        self.c1 = ConvBn(cin, cout, 3, 1, False, ts, True)
        self.c2 = ConvBn(cout, cout, 3, 1, False, ts, True)
        self.skip = None if cin == cout else nn.Sequential(nn.Linear(cin, cout, bias=False),
                                                           nn.BatchNorm1d(cout))

    def forward(self, x):
        y = self.c2(self.c1(x))
        s = x.features if self.skip is None else self.skip(x.features)
        return y.replace_feature(y.features + s)


class Level(nn.Module):
    def __init__(self, cin, cout, k, stride, transposed, ts_in):
        super().__init__()
        mid = cin if stride > 1 else cout
        ts_out = ts_in * stride if not transposed else ts_in // stride
        self.conv_in = ConvBn(cin, mid, k, stride, transposed, ts_in if not transposed else ts_in,
                              True)
        self.block = ResBlock(mid, cout, ts_out)

    def forward(self, x):
        return self.block(self.conv_in(x))


def cat(a, b):
    return a.replace_feature(torch.cat([a.features, b.features], 1))


class Unet(nn.Module):
    def __init__(self, w):
        super().__init__()
        e = [max(1, round(c * w)) for c in (32, 64, 128, 256)]
        d = max(1, round(64 * w))
        self.down = nn.ModuleList([Level(1, e[0], 5, 1, False, 1), Level(e[0], e[1], 3, 2, False, 1),
                                   Level(e[1], e[2], 3, 2, False, 2), Level(e[2], e[3], 3, 2, False, 4)])
        self.up = nn.ModuleList([Level(e[3], d, 3, 2, True, 8), Level(d + e[2], d, 3, 2, True, 4),
                                 Level(d + e[1], d, 3, 2, True, 2), Level(d + e[0], d, 3, 1, True, 1)])
        self.out_channels = d

    def forward(self, x):
        x0 = self.down[0](x)
        x1 = self.down[1](x0)
        x2 = self.down[2](x1)
        x3 = self.down[3](x2)
        u = self.up[0](x3)
        u = self.up[1](cat(u, x2))
        u = self.up[2](cat(u, x1))
        return self.up[3](cat(u, x0))


def mlp(cin, cout, bias, momentum):
    return nn.Sequential(nn.Linear(cin, cout, bias=bias), nn.BatchNorm1d(cout, momentum=momentum),
                         nn.LeakyReLU(0.2))


class MsSvConv(nn.Module):
    def __init__(self, width, grids):
        super().__init__()
        self.grids = grids
        self.unet = Unet(width)
        self.post = mlp(self.unet.out_channels, 32, True, 0.1)
        self.fusion = nn.Sequential(mlp(32 * len(grids), 32, False, 0.05), mlp(32, 32, False, 0.05))

    def forward(self, clouds):
        heads = []
        for g in self.grids:
            coords, rows, offset = [], [], 0
            for b, pts in enumerate(clouds):
                c = np.round(pts / g).astype(np.int64)
                uniq, inv = np.unique(c, axis=0, return_inverse=True)
                coords.append(np.concatenate([np.full((len(uniq), 1), b), uniq], 1))
                rows.append(inv.reshape(-1) + offset)
                offset += len(uniq)
            coords = np.concatenate(coords)
            coords[:, 1:] -= coords[:, 1:].min(axis=0)
            shape = (coords[:, 1:].max(axis=0) + 1).tolist()
            x = spconv.SparseConvTensor(torch.ones(len(coords), 1),
                                        torch.from_numpy(coords.astype(np.int32)), shape,
                                        len(clouds))
            f = self.unet(x).features[torch.from_numpy(np.concatenate(rows))]
            heads.append(F.normalize(self.post(f), dim=1, eps=1e-20))
        return F.normalize(self.fusion(torch.cat(heads, 1)), dim=1, eps=1e-20)


def hardest_contrastive(f0, f1, pos, num_pos=1024, num_hn=256, mp=0.1, mn=1.4):
    if len(pos) > num_pos:
        pos = pos[torch.randperm(len(pos))[:num_pos]]
    sel0 = torch.randperm(len(f0))[:num_hn]
    sel1 = torch.randperm(len(f1))[:num_hn]
    a, b = f0[pos[:, 0]], f1[pos[:, 1]]
    d01 = torch.cdist(a, f1[sel1])
    d10 = torch.cdist(b, f0[sel0])
    m01, i01 = d01.min(1)
    m10, i10 = d10.min(1)
    pos_loss = F.relu((a - b).pow(2).sum(1) - mp).mean()
    neg = 0.5 * (F.relu(mn - m01).pow(2).mean() + F.relu(mn - m10).pow(2).mean())
    return pos_loss + neg


def median_s(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", required=True)
    ap.add_argument("--case", choices=["forward", "train"], required=True)
    ap.add_argument("--width", type=float, default=1.0)
    ap.add_argument("--grids", type=float, nargs="+", default=[0.02, 0.04, 0.08])
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.threads > 1:
        raise SystemExit("spconv CPU is wrong with >1 thread (spconv issue #679)")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = MsSvConv(args.width, args.grids)
    params = sum(p.numel() for p in model.parameters())
    if args.case == "forward":
        cloud = np.loadtxt(f"{args.dir}/cloud.xyz", dtype=np.float32)
        model.eval()
        with torch.no_grad():
            model([cloud])  # warm-up
            t, times = median_s(lambda: model([cloud]), args.repeats)
        points = len(cloud)
    else:
        pairs = []
        for k in range(args.pairs):
            s = np.loadtxt(f"{args.dir}/pair{k}_src.xyz", dtype=np.float32)
            g = np.loadtxt(f"{args.dir}/pair{k}_tgt.xyz", dtype=np.float32)
            p = np.loadtxt(f"{args.dir}/pair{k}_pos.txt", dtype=np.int64, ndmin=2)
            pairs.append((s, g, p))
        off0 = np.cumsum([0] + [len(s) for s, _, _ in pairs])[:-1]
        off1 = np.cumsum([0] + [len(g) for _, g, _ in pairs])[:-1]
        pos = torch.from_numpy(np.concatenate([p + [o0, o1] for (_, _, p), o0, o1
                                               in zip(pairs, off0, off1)]))
        opt = torch.optim.SGD(model.parameters(), lr=0.1, momentum=0.8, weight_decay=1e-4)
        model.train()

        def step():
            opt.zero_grad()
            f0 = model([s for s, _, _ in pairs])
            f1 = model([g for _, g, _ in pairs])
            hardest_contrastive(f0, f1, pos).backward()
            opt.step()

        step()  # warm-up
        t, times = median_s(step, args.repeats)
        points = int(sum(len(s) + len(g) for s, g, _ in pairs))
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"engine": f"torch-{torch.__version__}+spconv", "case": args.case,
                      "width": args.width, "grids_m": args.grids, "threads": args.threads,
                      "params": params, "points": points, "median_s": t, "times_s": times,
                      "peak_rss_mib": peak_mib}))


if __name__ == "__main__":
    main()
