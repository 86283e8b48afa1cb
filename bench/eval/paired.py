#!/usr/bin/env python3
"""Paired comparison of two bench/eval/validation.sh outputs (issue #20's rule for changing a
default: a gain larger than the protocols' seed-to-seed noise, docs/MODELS.md).

usage: bench/eval/paired.py BASELINE_OUT CANDIDATE_OUT

For the indoor protocols (V1, V2) together, for O, for O2 and for both object protocols, the
mean of the per-registration differences of the inlier ratio (candidate - baseline; the same
protocol, seed, scene and pair on both sides) and that mean over its standard error (t)."""
import glob
import json
import math
import os
import statistics
import sys


def load(out):
    ratios = {}
    for protocol in ["V1", "V2", "O", "O2"]:
        for f in glob.glob(f"{out}/{protocol}/**/*.jsonl", recursive=True):
            # OUT/PROTOCOL/sSEED/...: the seed folder right under the protocol's (a folder
            # named like a seed higher up, e.g. target/eval/s16, is not it)
            seed = os.path.relpath(f, f"{out}/{protocol}").split(os.sep)[0]
            for line in open(f):
                r = json.loads(line)["result"]
                ratios[(protocol, seed, r["scene"], r["pair_id"])] = r["inlier_ratio"]
    return ratios


base, cand = load(sys.argv[1]), load(sys.argv[2])
for group in [("V1", "V2"), ("O",), ("O2",), ("O", "O2")]:
    keys = [k for k in base if k[0] in group and k in cand]
    if len(keys) < 2:
        print(f"{'+'.join(group)}: fewer than two paired registrations")
        continue
    d = [cand[k] - base[k] for k in keys]
    mean, se = statistics.mean(d), statistics.stdev(d) / math.sqrt(len(d))
    t = mean / se if se > 0 else float("inf") if mean else 0.0
    print(f"{'+'.join(group)}: {len(d)} paired, mean difference {mean:+.4f}, se {se:.4f}, t {t:.2f}")
