#!/usr/bin/env bash
# The rate table of docs/results.md: models scored by the engine on the
# first 20 held-out Synth4D episodes (seed 2026, [504, 524), 1024 points) at
# every episode length T, the same scripts played faster or slower, and on
# two sensors at other frame rates over the same durations (30 Hz: T 256 at
# --fps 30; 7.5 Hz: T 64 at --fps 7.5), which a model that records its
# rate steps at that rate, as pn4d-serve would (pn4d infer
# --source-rate-hz): online as a rate-aware session, offline as the batch
# endpoint (engine/stamped_forward.h).
#
#   scripts/rate-table.sh BUILD_DIR MODEL.pn4d [MODEL.pn4d ...]
#
# EPISODES=80 scores the whole held-out split ([504, 584)) instead of its
# first 20 (cached apart, in $PN4D_RATE_DATA/episodes80). SPLIT=val scores
# the 24 validation episodes ([480, 504), in $PN4D_RATE_DATA/val) instead,
# the split choices (a label margin, a model soup's mix) are made on.
# PRECISION=bf16 loads the models in bf16 (docs/design/precision.md;
# default fp32).
# Online (causal) models run --mode online, offline ones --mode offline.
# Prints one markdown table: frame accuracy, Edit and clip accuracy per
# column. Data is cached in $PN4D_RATE_DATA (default /tmp/pn4d-rate-data).
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: scripts/rate-table.sh BUILD_DIR MODEL.pn4d [MODEL.pn4d ...]" >&2
  exit 2
fi
build=$1
shift
pn4d="$build/bin/pn4d"
[ -x "$pn4d" ] || { echo "rate-table: $pn4d not found (build first)" >&2; exit 2; }
data=${PN4D_RATE_DATA:-/tmp/pn4d-rate-data}
episodes=${EPISODES:-20}
case "$episodes" in
  '' | *[!0-9]*) echo "rate-table: EPISODES='$episodes'; expected a count of episodes, 1 to 80" >&2; exit 2 ;;
esac
if [ "$episodes" -lt 1 ] || [ "$episodes" -gt 80 ]; then
  echo "rate-table: EPISODES=$episodes; expected 1 to 80 (the held-out split has 80)" >&2
  exit 2
fi
[ "$episodes" != 20 ] && data="$data/episodes$episodes"
first=504
case "${SPLIT:-test}" in
  test) ;;
  val) first=480; episodes=24; data="${PN4D_RATE_DATA:-/tmp/pn4d-rate-data}/val" ;;
  *) echo "rate-table: SPLIT='$SPLIT'; expected test or val" >&2; exit 2 ;;
esac
mkdir -p "$data"

# column name, frames, fps
columns=("T64 64 15" "T96 96 15" "T128 128 15" "T192 192 15" "T256 256 15" "30Hz 256 30" "7.5Hz 64 7.5")
for c in "${columns[@]}"; do
  read -r name frames fps <<<"$c"
  f="$data/$name.h5"
  if [ ! -f "$f" ]; then
    "$pn4d" synth --seed 2026 --first-episode "$first" --episodes "$episodes" --frames "$frames" --fps "$fps" \
      --points 1024 --out "$f" --quiet >&2
  fi
done

results=$(mktemp)
trap 'rm -f "$results"' EXIT
for model in "$@"; do
  mode=online
  if "$pn4d" infer --model "$model" --data "$data/T64.h5" --mode online --episodes 1 --json \
    >/dev/null 2>&1; then mode=online; else mode=offline; fi
  for c in "${columns[@]}"; do
    read -r name frames fps <<<"$c"
    rate_args=()
    [ "$fps" != 15 ] && rate_args=(--source-rate-hz "$fps")
    echo "rate-table: $model $mode $name" >&2
    "$pn4d" infer --model "$model" --mode "$mode" --data "$data/$name.h5" --json \
      --precision "${PRECISION:-fp32}" "${rate_args[@]}" | python3 -c '
import json, sys
r = json.load(sys.stdin)["metrics"]
print(sys.argv[1], sys.argv[2], sys.argv[3], r["acc"], r["edit"], r.get("clip_acc", -1))
' "$model" "$mode" "$name" >>"$results"
  done
done

python3 - "$results" <<'EOF'
import sys
rows = {}
order = []
names = []
for line in open(sys.argv[1]):
    model, mode, name, acc, edit, clip = line.split()
    key = (model, mode)
    if key not in rows:
        rows[key] = {}
        order.append(key)
    if name not in names:
        names.append(name)
    rows[key][name] = (float(acc), float(edit), float(clip))
print("| model | mode | metric | " + " | ".join(names) + " |")
print("|---|---|---|" + "---:|" * len(names))
for key in order:
    model, mode = key
    for i, metric in enumerate(["frame acc", "Edit", "clip acc"]):
        vals = [rows[key][n][i] for n in names]
        if metric == "clip acc" and all(v < 0 for v in vals):
            continue
        cells = " | ".join("%.1f" % v if v >= 0 else "" for v in vals)
        print("| %s | %s | %s | %s |" % (model, mode, metric, cells))
EOF
