#!/usr/bin/env bash
# A dataset evaluated on many machines: one Slurm array task per shard, then one merge job.
#
#   N=8 EVAL="--dataset 3dmatch --root /data/3dmatch --descriptor fpfh --estimator teaser" \
#     bench/eval/slurm-array.sh OUT
#
# Every task runs `msreg eval $EVAL --shard I/N --json OUT/shard-I.jsonl` (the installed
# binary: `cargo install --path crates/cli`; MSREG=path overrides it); the merge job, which
# starts when every task has ended, joins the shards into OUT (the results, table and charts
# an unsharded run writes, pair for pair). OUT must be on a file system every node sees.
#SBATCH --job-name=msreg-eval
set -euo pipefail
OUT=${1:?usage: N=.. EVAL=".." $0 OUT}
N=${N:?set N, the number of shards}
MSREG=${MSREG:-msreg}
mkdir -p "$OUT"
# shellcheck disable=SC2086  # EVAL is a list of flags
array=$(sbatch --parsable --array=0-$((N - 1)) --output="$OUT/shard-%a.log" \
  --wrap="$MSREG eval $EVAL --quiet --out $OUT --shard \$SLURM_ARRAY_TASK_ID/$N --json $OUT/shard-\$SLURM_ARRAY_TASK_ID.jsonl")
shards=$(for i in $(seq 0 $((N - 1))); do printf '%s ' "$OUT/shard-$i.jsonl"; done)
# afterany: a failed shard still leaves its finished pairs; merge reports the missing ones.
sbatch --dependency=afterany:"$array" --output="$OUT/merge.log" \
  --wrap="$MSREG eval $EVAL --quiet --out $OUT --merge $shards"
echo "submitted array $array ($N shards) and its merge; results in $OUT"
