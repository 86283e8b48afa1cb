#!/usr/bin/env bash
# The rotation and density sweeps of issue #20 on the shared pair list (3DMatch thresholds).
# usage: bench/eval/sweeps.sh BIN OUT METHOD...   METHOD: fpfh | default | pretrained | indoor | FILE.safetensors
# The rotation sweep turns each source by a fixed angle; the density sweep thins each source
# under a seeded uniform rotation (--perturb so3).
set -u
X=$1; O=$2; shift 2
D=../shared/data
P="--dataset pairs --root $D --pairs configs/eval/shared-pairs.txt --voxel 0.025 --max-rre-deg 15 --max-rte-m 0.3 --refine --quiet --out $O"
for m in "$@"; do
  case $m in
    fpfh) L="--descriptor fpfh --estimator ransac" ;;
    pretrained) L="--descriptor msvconv --model models/msvconv-pretrained-w025.safetensors --estimator teaser" ;;
    default) L="--descriptor msvconv --estimator teaser" ;;
    indoor) L="--descriptor msvconv --model models/msvconv-indoor-w025.safetensors --estimator teaser" ;;
    *) L="--descriptor msvconv --model $m --estimator teaser" ;;
  esac
  $X eval $P $L --sweep rotation
  $X eval $P $L --perturb so3 --sweep density
done
