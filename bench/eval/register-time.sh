#!/usr/bin/env bash
# Issue #20's speed comparison: the learned register (default model + TEASER + ICP) against
# FPFH + RANSAC + ICP on 3DMatch redkitchen 1 -> 0, RUNS runs each alternating, 2 threads;
# one JSON timing line per run, `uptime` before and after (docs/BENCHMARKS.md).
# usage: bench/eval/register-time.sh BIN [RUNS]
set -eu
X=$1; RUNS=${2:-5}
D=../shared/data/3dmatch/7-scenes-redkitchen
uptime
J=$(mktemp)
for _ in $(seq "$RUNS"); do
  for d in "fpfh --estimator ransac" "msvconv --estimator teaser"; do
    # The JSON goes to a file and is read after the run: a reader started beside the run
    # would take CPU from it.
    # shellcheck disable=SC2086
    RAYON_NUM_THREADS=2 "$X" register $D/cloud_bin_1.ply $D/cloud_bin_0.ply --voxel 0.025 \
      --descriptor $d --json > "$J"
    python3 -c "
import json, sys
j = json.load(open(sys.argv[1]))
print(j['descriptor'], j['n_correspondences'], j['n_inliers'],
      {k: round(v, 3) for k, v in j['timings_s'].items()})" "$J"
  done
done
rm -f "$J"
uptime
