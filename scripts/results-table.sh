#!/usr/bin/env bash
# Trains every row of docs/results.md's tables from config/train/table/ into
# runs/table/<row>/ (log.csv, curves, and model.pn4d scored by the engine on
# the test split at export), then prints the tables with each model's
# engine latency (scripts/results-table.py). Rows are grouped in jobs: a
# 4DMAP pretraining and the fine-tunings that start from it. A finished row
# is skipped and an interrupted one resumes from its checkpoint, so the
# script picks up where it stopped. Two instances can share the work (one
# per core): each job is locked while it runs, and REVERSE=1 walks the jobs
# from the end.
#   scripts/results-table.sh [BUILD_DIR]    (default build)
set -euo pipefail
build=${1:-build}
train=$build/bin/pn4d-train
[ -x "$train" ] || { echo "results-table.sh: $train not built (scripts/build.sh)" >&2; exit 2; }
jobs=("mtmt_online" "pointnet2" "mtmt_offline" "tttt_online" "mmmm_online"
      "4dmap_mask50 finetune_mask50_online finetune_mask50_offline labels10_finetune_online"
      "labels10_scratch_online" "ttmm_online" "mmtt_online" "tmtm_online"
      "4dmap_mask25 finetune_mask25_online" "4dmap_mask75 finetune_mask75_online"
      "4dmap_mask90 finetune_mask90_online")
order=("${!jobs[@]}")
if [ -n "${REVERSE:-}" ]; then
  order=(); for (( i=${#jobs[@]}-1; i>=0; i-- )); do order+=("$i"); done
fi
mkdir -p runs/table

run_row() {
  local row=$1 out=runs/table/$1
  if [ -f "$out/model.pn4d" ] || [ -f "$out/encoder.pn4d" ]; then return 0; fi
  local resume=()
  [ -f "$out/checkpoint.pt" ] && resume=(--resume)
  echo "== $row ($(date -u +%H:%M:%S))"
  /usr/bin/time -f "$row: %e s wall" "$train" train --quiet \
    --config "config/train/table/$row.textproto" --out "$out" "${resume[@]}" > "$out.log" 2>&1 \
    || { echo "$row failed: see $out.log" >&2; return 1; }
  tail -1 "$out.log"
}

for i in "${order[@]}"; do
  job=${jobs[$i]}
  lock=runs/table/.job$i.lock
  (
    flock -n 9 || { echo "== job '$job': another instance has it"; exit 0; }
    for row in $job; do run_row "$row"; done
  ) 9> "$lock"
done
# Every job done (by this instance or another): the tables.
for i in "${!jobs[@]}"; do flock 9 9> "runs/table/.job$i.lock"; done
python3 scripts/results-table.py --latency "$build"
