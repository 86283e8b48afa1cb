#!/usr/bin/env bash
# Issue #22's low-overlap validation protocol, what low-overlap recipes are chosen by (never a
# held-out figure): pairs of distinct simulated depth scans of 16 procedural rooms furnished
# with the split's validation meshes (the dragons; `simulate-rooms`, room seeds 1 000 000 up,
# clear of every training run's), each source under a seeded SO(3) rotation, cropped to
# 30-10 % overlap as bench/eval/overlap.sh crops the held-out pairs, FPFH with each estimator
# (+ ICP), seeds 0, 1 and 2 (docs/RESULTS.md, "Low overlap"). One room's full overlap is
# below 30 %: that level has 15 problems per seed, and eval exits 1 for the failed pair.
# usage: bench/eval/overlap-validation.sh BIN OUT [ESTIMATOR...]   (default: ransac sc2 mac)
#   EXTRA="--knn 1" bench/eval/overlap-validation.sh ...: extra eval flags
#   DESC="--descriptor msvconv" bench/eval/overlap-validation.sh ...: another descriptor
#   SEEDS="0 1 2 3 4" bench/eval/overlap-validation.sh ...: other seeds (default 0 1 2)
#   FRAMES=10 bench/eval/overlap-validation.sh ...: each view fuses 10 depth frames along a
#     0.5 m camera path, as a 3DMatch fragment does (rooms in target/val-rooms-f10)
set -eu
X=$1; O=$2; shift 2
E=${*:-ransac sc2 mac}
D=../shared/data
R=target/val-rooms${FRAMES:+-f$FRAMES}
G="simulate-rooms --out $R --rooms 16 --min-overlap 0.6 --meshes \
$D/meshes/misc/dragon_vrip_res3.ply.gz $D/meshes/misc/dragon_vrip_res4.ply.gz${FRAMES:+ --frames $FRAMES}"
# The rooms are made once; a folder made by other arguments, or before the simulators
# wrote sensors.txt (and kept fused frames' noise seeds apart), is made again.
if [ "$(cat "$R/generated-by.txt" 2>/dev/null)" != "$G" ] || [ ! -f "$R/room-000/sensors.txt" ]; then
  rm -rf "$R"
  # shellcheck disable=SC2086
  "$X" $G > /dev/null
  echo "$G" > "$R/generated-by.txt"
fi
for s in ${SEEDS:-0 1 2}; do
  for e in $E; do
    # shellcheck disable=SC2086
    "$X" eval --dataset scans --root "$R" --voxel 0.025 --max-rre-deg 15 --max-rte-m 0.3 \
      ${DESC:---descriptor fpfh} --estimator "$e" --refine --perturb so3 --sweep overlap --seed "$s" \
      --quiet --out "$O/seed$s" ${EXTRA:-} > /dev/null || [ $? -eq 1 ]  # 1: a pair failed
  done
done
# Registered per method and level, summed over the seeds.
python3 - "$O" <<'PY'
import collections, glob, json, sys
levels = ["none", "overlap_0_3", "overlap_0_2", "overlap_0_15", "overlap_0_1"]
ok, n = collections.defaultdict(collections.Counter), collections.defaultdict(collections.Counter)
for f in glob.glob(f"{sys.argv[1]}/seed*/sweeps/*/*/*.jsonl"):
    method, level = f.split("/")[-2], f.split("/")[-1][:-6]
    lines = []
    for text in open(f):
        try:
            lines.append(json.loads(text))
        except json.JSONDecodeError:  # a line cut by an interrupted run
            pass
    # As eval resumes: the file's latest run only, each pair once.
    latest = {(l["result"]["scene"], l["result"]["pair_id"]): l["result"]
              for l in lines if lines and l["run"] == lines[-1]["run"]}
    for r in latest.values():
        ok[method][level] += r["success"]
        n[method][level] += 1
print("| method | " + " | ".join(levels) + " | 10-20 % |")
for m in sorted(ok):
    cells = [f"{ok[m][l]} / {n[m][l]}" for l in levels]
    print(f"| {m} | " + " | ".join(cells) + f" | {sum(ok[m][l] for l in levels[2:])} |")
PY
