#!/usr/bin/env bash
# The overlap sweep of issue #22: held-out 3DMatch and RGB-D pairs cropped to 30-10 % overlap,
# each source under a seeded SO(3) rotation, FPFH with each estimator (+ ICP), three seeds.
# usage: bench/eval/overlap.sh BIN OUT [ESTIMATOR...]   (default: ransac sc2 teaser fgr)
#   EXTRA="--knn 3" bench/eval/overlap.sh ...: extra eval flags (the k-nearest matches)
#   DESC="--descriptor msvconv --model FILE" bench/eval/overlap.sh ...: another descriptor
set -u
X=$1; O=$2; shift 2
E=${*:-ransac sc2 teaser fgr}
D=../shared/data
for seed in 0 1 2; do
  for e in $E; do
    C="${DESC:---descriptor fpfh} --estimator $e --refine --perturb so3 --sweep overlap --seed $seed --quiet ${EXTRA:-}"
    $X eval --dataset pairs --root $D --pairs configs/eval/shared-pairs.txt --voxel 0.025 \
      --max-rre-deg 15 --max-rte-m 0.3 $C --out $O/seed$seed
    $X eval --dataset 3dmatch --root $D/3dmatch --voxel 0.025 $C --out $O/seed$seed
    $X eval --dataset rgbd --root $D/rgbd --voxel 0.025 $C --out $O/seed$seed
  done
done
