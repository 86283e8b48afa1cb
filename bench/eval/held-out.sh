#!/usr/bin/env bash
# Held-out evaluation of issue #20 under a seeded SO(3) rotation of every source.
# usage: bench/eval/held-out.sh BIN OUT METHOD...
#   BIN: an xtask binary (target/release/xtask); OUT: the output folder;
#   METHOD: fpfh | default (the default of --descriptor msvconv, held out) | pretrained |
#   indoor | object | FILE.safetensors (a model file).
# Models trained on none of the pairs run under --split (refused otherwise); the indoor and
# object models, which trained on some of them, run without it and are marked transductive.
set -u
X=$1; O=$2; shift 2
D=../shared/data
S="--split configs/splits/shared-data.toml"
for m in "$@"; do
  case $m in
    fpfh) L="--descriptor fpfh --estimator ransac"; LB="$L"; SPLIT="$S" ;;
    pretrained) L="--descriptor msvconv --model models/msvconv-pretrained-w025.safetensors --estimator teaser"; LB="$L"; SPLIT="$S" ;;
    default) L="--descriptor msvconv --estimator teaser"; LB="$L"; SPLIT="$S" ;;
    indoor) L="--descriptor msvconv --model models/msvconv-indoor-w025.safetensors --estimator teaser"; LB="$L"; SPLIT="" ;;
    object) L="--descriptor msvconv --model models/msvconv-object-fine-w025.safetensors --estimator teaser"; LB="$L"; SPLIT="" ;;
    *) L="--descriptor msvconv --model $m --estimator teaser"; LB="$L"; SPLIT="$S" ;;
  esac
  $X eval --dataset 3dmatch --root $D/3dmatch $L --voxel 0.025 --refine --perturb so3 $SPLIT --out $O/3dmatch --quiet
  $X eval --dataset pairs --root $D --pairs configs/eval/shared-pairs.txt --voxel 0.025 \
    --max-rre-deg 15 --max-rte-m 0.3 $L --refine --perturb so3 $SPLIT --out $O/pairs --quiet
  $X eval --dataset rgbd --root $D/rgbd $L --voxel 0.025 --refine --perturb so3 $SPLIT --out $O/rgbd --quiet
  $X eval --dataset scans --root $D/bunny --voxel 0.002 --tau1 0.008 --max-rre-deg 5 --max-rte-m 0.005 \
    $LB --refine --perturb so3 $SPLIT --out $O/bunny --quiet
done
