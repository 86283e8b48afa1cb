#!/usr/bin/env bash
# Issue #20's validation protocols, what recipes and checkpoints are chosen by (never a
# held-out figure): V1 / V2 the split's validation scans paired with themselves (thinned to
# half / one band in two, 5 mm noise), O the split's dragon meshes seen as turntable scans
# (simulate-scans: four views 45° apart at the bunny's size), registered at the bunny's
# protocol; O2 the same for the four scanned CGAL meshes that split v2 moves to validation
# (configs/splits/shared-data-v2.toml: a model trained under split v1 saw them, so O2 ranks
# only split-v2 models); each source under a seeded SO(3) rotation, seeds 0, 1 and 2
# (docs/MODELS.md).
# usage: bench/eval/validation.sh BIN OUT METHOD [PROTOCOLS]
#   METHOD: fpfh | a model file (or checkpoint); PROTOCOLS: any of "V1 V2 O O2" (default
#   "V1 V2 O")
#   SEEDS="0 1 2 3 4" bench/eval/validation.sh ...: other seeds (default 0 1 2)
set -eu
X=$1; O=$2; M=$3; P=${4:-"V1 V2 O"}
D=../shared/data
S=target/val-objects
S2=target/val-objects2
case $M in
  fpfh) L="--descriptor fpfh --estimator ransac" ;;
  *) L="--descriptor msvconv --model $M --estimator teaser" ;;
esac
for r in 3 4; do
  [ -f "$S/dragon-res$r/poses_world_from_scan.txt" ] || "$X" simulate-scans \
    "$D/meshes/misc/dragon_vrip_res$r.ply.gz" --out "$S/dragon-res$r" --views 4 --step-deg 45 --seed $r
done
case " $P " in *" O2 "*)
  i=0
  for m in armadillo ChineseDragon-10kv lion-head mannequin-devil; do
    i=$((i + 1))
    [ -f "$S2/$m/poses_world_from_scan.txt" ] || "$X" simulate-scans \
      "$D/meshes/cgal/$m.off" --out "$S2/$m" --views 4 --step-deg 45 --seed $i
  done ;;
esac
V="--dataset pairs --root . --pairs configs/eval/validation-self-pairs.txt --voxel 0.025 --refine"
for s in ${SEEDS:-0 1 2}; do
  for p in $P; do
    # shellcheck disable=SC2086
    case $p in
      V1) "$X" eval $V --perturb so3 --perturb thin:0.5 --perturb noise:0.005 $L --seed $s --out "$O/V1/s$s" --quiet ;;
      V2) "$X" eval $V --perturb so3 --perturb bands:2 --perturb noise:0.005 $L --seed $s --out "$O/V2/s$s" --quiet ;;
      O | O2)
        if [ "$p" = O ]; then R=$S; else R=$S2; fi
        "$X" eval --dataset scans --root "$R" --voxel 0.002 --tau1 0.008 --max-rre-deg 5 \
          --max-rte-m 0.005 --perturb so3 --refine $L --seed $s --out "$O/$p/s$s" --quiet ;;
      *) echo "unknown protocol $p (V1, V2, O or O2)" >&2; exit 2 ;;
    esac
  done
done
# The mean inlier ratio per protocol over seeds and pairs.
python3 - "$O" <<'PY'
import glob, json, statistics, sys
for p in ["V1", "V2", "O", "O2"]:
    v = [json.loads(l)["result"]["inlier_ratio"]
         for f in glob.glob(f"{sys.argv[1]}/{p}/**/*.jsonl", recursive=True) for l in open(f)]
    if v:
        print(f"{p}: mean inlier ratio {statistics.mean(v):.3f} over {len(v)} registrations")
PY
