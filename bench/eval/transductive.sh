#!/usr/bin/env bash
# Issue #20's transfer measurement: MINUTES of UDGE (unsupervised, no pose read) on the
# held-out indoor scans themselves, then the held-out indoor evaluation of the adapted model.
# A transductive figure: the adapted model has trained on the scans it registers, so the
# evaluations run without --split and the docs label them as such, beside the held-out one.
# The pairs are made as the general model's were (configs/udge/general-indoor.toml).
# usage: bench/eval/transductive.sh BIN OUT MODEL MINUTES
#   BIN: an xtask binary (training wants a release build); MODEL: the general model file.
set -eu
X=$1; O=$2; M=$3; MIN=$4
D=../shared/data
mkdir -p "$O"
A="$O/adapted.safetensors"
# The held-out indoor scans: the redkitchen fragments and the RGB-D depth frames (udge
# back-projects them); val-pairs 0: every scan is trained on. The moved and voxelised pairs'
# files make no UDGE pair under this pair generation (no crop pair overlaps), so they are
# evaluated unadapted-on (the moved pair's source is redkitchen's cloud_bin_1, adapted on).
$X udge --model "$M" --preset 3dmatch --pairs-config configs/udge/general-indoor.toml \
  --scans "$D/3dmatch/7-scenes-redkitchen" "$D/rgbd" \
  --steps 100000 --lr 0.05 --steps-per-epoch 100 --val-pairs 0 --validate-every 100000 \
  --minutes "$MIN" --out "$A" > "$O/udge.log" 2>&1
L="--descriptor msvconv --model $A --estimator teaser"
$X eval --dataset 3dmatch --root $D/3dmatch $L --voxel 0.025 --refine --perturb so3 --out $O/3dmatch --quiet
$X eval --dataset pairs --root $D --pairs configs/eval/shared-pairs.txt --voxel 0.025 \
  --max-rre-deg 15 --max-rte-m 0.3 $L --refine --perturb so3 --out $O/pairs --quiet
$X eval --dataset rgbd --root $D/rgbd $L --voxel 0.025 --refine --perturb so3 --out $O/rgbd --quiet
