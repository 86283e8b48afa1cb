#!/usr/bin/env bash
# Issue #20 item 7: training throughput of the general model's recipe (run H of
# docs/MODELS.md, from scratch, no validation), STEPS steps on 2 threads; prints the
# trainer's last progress line (pairs / s) and the wall time, with `uptime` before and after.
# usage: bench/eval/train-throughput.sh BIN [STEPS] [DATA]   (run from the checkout's root)
set -eu
X=$1; STEPS=${2:-60}; D=${3:-../shared/data}
OUT=$(mktemp -d)
SCANS="$D/3dmatch/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_2.ply \
  $D/eth/gazebo_summer/eth_gazebo_summer_Hokuyo_10.ply $D/kinect/office1.pcd \
  $D/kinect/milk_cartoon_all_small_clorox.pcd $D/kinect/table_scene_mug_stereo_textured.pcd"
# shellcheck disable=SC2010
MESHES=$(ls "$D"/meshes/modelnet/*.off "$D"/meshes/cgal/*.off | grep -v bunny00)
uptime
start=$(date +%s.%N)
# shellcheck disable=SC2086
RAYON_NUM_THREADS=2 "$X" train --config configs/model/fpfh_histogram_b25mm_3grid.toml \
  --split configs/splits/shared-data.toml --preset 3dmatch \
  --pairs-config configs/udge/general-indoor.toml --scans $SCANS \
  --simulated-rooms 32 --simulated-meshes $MESHES --simulated-laser 0.3 \
  --steps "$STEPS" --lr 0.05 --steps-per-epoch 100 --validate-every 1000000 --val-pairs 1 \
  --out "$OUT/m.safetensors" --checkpoint "$OUT/m.ckpt" 2>&1 | grep -i "pairs/s\|pairs / s" | tail -1
echo "wall $(echo "$(date +%s.%N) - $start" | bc) s for $STEPS steps"
uptime
rm -rf "$OUT"
