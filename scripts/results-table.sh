#!/usr/bin/env bash
# Trains every row of docs/results.md's tables, one after the other, from
# config/train/table/ into runs/table/<row>/ (each: log.csv, curves, and
# model.pn4d scored by the engine on the test split), then prints the table
# (scripts/results-table.py). A row whose run folder already holds its
# result is skipped, so the script resumes where it stopped. Pretraining
# rows run before the fine-tuning rows that start from them.
#   scripts/results-table.sh [BUILD_DIR]    (default build)
set -euo pipefail
build=${1:-build}
train=$build/bin/pn4d-train
[ -x "$train" ] || { echo "results-table.sh: $train not built (scripts/build.sh)" >&2; exit 2; }
rows=(mtmt_online pointnet2 mtmt_offline tttt_online mmmm_online
      4dmap_mask50 finetune_mask50_online finetune_mask50_offline
      labels10_scratch_online labels10_finetune_online
      ttmm_online mmtt_online tmtm_online
      4dmap_mask25 finetune_mask25_online 4dmap_mask75 finetune_mask75_online
      4dmap_mask90 finetune_mask90_online)
mkdir -p runs/table
for row in "${rows[@]}"; do
  out=runs/table/$row
  if [ -f "$out/model.pn4d" ] || [ -f "$out/encoder.pn4d" ]; then
    echo "== $row: done already ($out)"
    continue
  fi
  resume=()
  [ -f "$out/checkpoint.pt" ] && resume=(--resume)
  echo "== $row ($(date -u +%H:%M:%S))"
  /usr/bin/time -f "$row: %e s wall" "$train" train --quiet --config "config/train/table/$row.textproto" \
    --out "$out" "${resume[@]}" > "$out.log" 2>&1 || { echo "$row failed: see $out.log" >&2; exit 1; }
  tail -1 "$out.log"
done
