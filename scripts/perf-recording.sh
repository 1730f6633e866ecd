#!/usr/bin/env bash
# The recording store's measurements (docs/performance.md, "Recording
# store"), run inside a private network namespace:
#   1. online latency with recording off and on, alternating in one run:
#      RUNS pairs of (pn4d-serve, pn4d loadgen 8 streams x RATE Hz for
#      STEP_S s), the same config but --record; end-to-end p99 of each;
#   2. the store's bytes per frame (payload and file) from the "on" runs;
#   3. `pn4d batch --bag` throughput over one-episode bags of 1k and 10k
#      frames, RUNS times each (and 100k once, with BIG=1);
#   4. windowed stitching against one pass: 20 Synth4D episodes of 256
#      frames labelled with --window 256 (one pass) and smaller windows;
#   5. batch from the service's store over DDS: pn4d-serve --record fills a
#      store with one stream of 1k and 10k frames (100k with BIG=1), then
#      `pn4d batch --stream S --from-store` asks a pn4d-serve on that store
#      for the whole range, RUNS times, each beside `pn4d batch --bag` over
#      the same store topic (same model, window and clouds, run at the
#      batch threads' niceness): frames/s of each and their ratio per run.
# Usage: scripts/netns-exec.sh scripts/perf-recording.sh OUT_DIR
# Env: RUNS (3), RATE (49.25 Hz per stream: half the 788 frames/s capacity
# of docs/performance.md), STEP_S (10), DOMAIN (87), BIG (0), PARTS (the
# parts to run: "latency batch stitch store"), SERVE_CONFIG (the service's
# config, config/serve.textproto), STORE_SIZES (part 5's stream lengths,
# "1000 10000"), FILL_RATE (part 5's recording rate, 200 Hz).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="$root/build/bin"
out="${1:?usage: perf-recording.sh OUT_DIR}"
runs="${RUNS:-3}"
rate="${RATE:-49.25}"
step_s="${STEP_S:-10}"
domain="${DOMAIN:-87}"
mkdir -p "$out"
cd "$root"
log() { echo "== $*" >&2; }
dds=(--domain "$domain" --dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_shm)
parts="${PARTS:-latency batch stitch store}"
serve_config="${SERVE_CONFIG:-config/serve.textproto}"
part() { [[ " $parts " == *" $1 "* ]]; }

if part latency; then
for r in $(seq 1 "$runs"); do
  for mode in off on; do
    record=()
    if [ "$mode" = on ]; then
      rm -rf "$out/store-$r"
      record=(--record "$out/store-$r")
    fi
    log "run $r, recording $mode"
    "$bin/pn4d-serve" -c "$serve_config" "${dds[@]}" --log-level warn "${record[@]}" \
      >"$out/serve-$mode-$r.log" 2>&1 &
    serve=$!
    "$bin/pn4d" loadgen "${dds[@]}" --streams 8 --rate "$rate" --duration "$step_s" \
      --stream-prefix "lg$r-" --json "$out/lg-$mode-$r.json" >"$out/lg-$mode-$r.md" || true
    kill -INT "$serve"
    wait "$serve" || true
  done
done

python3 - "$out" "$runs" <<'EOF'
import json, os, sqlite3, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
def p99(path):
    step = json.load(open(path))["steps"][0]
    e2e = step["latency"]["end_to_end"]
    return float(e2e["p99_ms"]), step["labelled"], step["sent"]
rows, ratios, per_frame, file_per_frame = [], [], [], []
for r in range(1, runs + 1):
    off, lo, so = p99(f"{out}/lg-off-{r}.json")
    on, ln, sn = p99(f"{out}/lg-on-{r}.json")
    ratios.append(on / off)
    store = f"{out}/store-{r}"
    db = next(os.path.join(store, f) for f in os.listdir(store) if f.endswith(".db3"))
    c = sqlite3.connect(db)
    frames = c.execute("SELECT COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id "
                       "WHERE t.type = 'sensor_msgs/msg/PointCloud2'").fetchone()[0]
    payload = c.execute("SELECT SUM(length(data)) FROM messages").fetchone()[0]
    per_frame.append(payload / frames)
    file_per_frame.append(os.path.getsize(db) / frames)
    rows.append(f"| {r} | {off:.2f} ({so} sent, {lo} labelled) | {on:.2f} ({sn} sent, {ln} labelled)"
                f" | {on / off:.3f} | {frames} | {payload / frames:.0f} | {os.path.getsize(db) / frames:.0f} |")
print("| run | p99 off ms | p99 on ms | on / off | frames stored | payload B/frame | file B/frame |")
print("|---|---|---|---:|---:|---:|---:|")
print("\n".join(rows))
print(f"\non/off p99 ratio: median {statistics.median(ratios):.3f}, range {min(ratios):.3f}..{max(ratios):.3f}")
print(f"payload bytes/frame (cloud + label): median {statistics.median(per_frame):.0f}; "
      f"file bytes/frame: median {statistics.median(file_per_frame):.0f}")
EOF
fi

if part batch; then
sizes=(1000 10000)
if [ "${BIG:-0}" = 1 ]; then sizes+=(100000); fi
for n in "${sizes[@]}"; do
  rm -rf "$out/bag-$n"
  log "synth bag of $n frames"
  "$bin/pn4d" synth --bag "$out/bag-$n" --episodes 1 --frames "$n" --points 1024 --quiet
  n_runs="$runs"
  if [ "$n" = 100000 ]; then n_runs=1; fi
  for r in $(seq 1 "$n_runs"); do
    log "batch --bag over $n frames, run $r"
    "$bin/pn4d" batch --bag "$out/bag-$n" --window 512 --overlap 128 \
      >"$out/batch-$n-$r.md" 2>/dev/null
  done
done
python3 - "$out" "$runs" "${sizes[@]}" <<'EOF'
import statistics, sys
out, runs, sizes = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
print("\n| frames | windows | frames/s median | range |\n|---:|---:|---:|---|")
for n in sizes:
    fps, windows = [], ""
    for r in range(1, (1 if n == "100000" else runs) + 1):
        row = [l for l in open(f"{out}/batch-{n}-{r}.md") if l.startswith("| /")][0].split("|")
        windows = row[3].strip()
        fps.append(float(row[5]))
    print(f"| {n} | {windows} | {statistics.median(fps):.0f} | {min(fps):.0f}..{max(fps):.0f} |")
EOF
fi

if part store; then
read -r -a sizes <<<"${STORE_SIZES:-1000 10000}"
if [ "${BIG:-0}" = 1 ]; then sizes+=(100000); fi
fill_rate="${FILL_RATE:-200}"
for n in "${sizes[@]}"; do
  store="$out/sstore-$n"
  rm -rf "$store"
  log "store batch: recording $n frames of one stream at $fill_rate Hz"
  "$bin/pn4d-serve" -c "$serve_config" "${dds[@]}" --log-level warn --record "$store" \
    >"$out/sstore-fill-$n.log" 2>&1 &
  serve=$!
  "$bin/pn4d" loadgen "${dds[@]}" --streams 1 --rate "$fill_rate" \
    --duration "$(python3 -c "print($n / $fill_rate)")" --stream-prefix "s$n-" \
    --drain-timeout 30 >"$out/sstore-fill-$n.md" || true
  kill -INT "$serve"
  wait "$serve" || true
  topic=$(python3 -c '
import os, sqlite3, sys
db = next(os.path.join(sys.argv[1], f) for f in os.listdir(sys.argv[1]) if f.endswith(".db3"))
print(sqlite3.connect(db).execute(
    "SELECT name FROM topics WHERE name LIKE '"'"'/pn4d_store/%/points'"'"'").fetchone()[0])
' "$store")
  "$bin/pn4d-serve" -c "$serve_config" "${dds[@]}" --log-level warn --record "$store" \
    >"$out/sstore-serve-$n.log" 2>&1 &
  serve=$!
  for r in $(seq 1 "$runs"); do
    log "store batch over $n frames, run $r: through the service, then pn4d batch --bag"
    t0=$(date +%s.%N)
    "$bin/pn4d" batch "${dds[@]}" --stream "s$n-0" --from-store --first-seq 0 \
      --last-seq 18446744073709551615 --timeout-ms 120000 >"$out/sstore-svc-$n-$r.md" \
      2>"$out/sstore-svc-$n-$r.err" || true
    t1=$(date +%s.%N)
    echo "wall_s $(python3 -c "print($t1 - $t0)")" >>"$out/sstore-svc-$n-$r.md"
    # At the batch threads' niceness (batch.nice, 10): on a busy machine
    # both get the same share of the cores.
    nice -n 10 "$bin/pn4d" batch --bag "$store" --topic "$topic" --window 512 --overlap 128 \
      >"$out/sstore-bag-$n-$r.md" 2>/dev/null || true
  done
  kill -INT "$serve"
  wait "$serve" || true
done
python3 - "$out" "$runs" "${sizes[@]}" <<'EOF'
import re, statistics, sys
out, runs, sizes = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
print("\n| frames | run | service frames/s (compute) | service frames/s (wall, with discovery) "
      "| pn4d batch --bag frames/s | service / bag | frames |")
print("|---:|---:|---:|---:|---:|---:|---|")
for n in sizes:
    ratios = []
    for r in range(1, runs + 1):
        svc = open(f"{out}/sstore-svc-{n}-{r}.md").read()
        m = re.search(r": (\d+) frames in ([0-9.e+]+) ms, (\d+) reply chunks", svc)
        if not m:
            print(f"| {n} | {r} | failed: see sstore-svc-{n}-{r}.err | | | | |")
            continue
        frames, ms, chunks = int(m.group(1)), float(m.group(2)), int(m.group(3))
        wall = float(re.search(r"wall_s ([0-9.]+)", svc).group(1))
        row = [l for l in open(f"{out}/sstore-bag-{n}-{r}.md") if l.startswith("| /")][0].split("|")
        bag_fps = float(row[5])
        svc_fps = frames / (ms / 1000)
        ratios.append(svc_fps / bag_fps)
        same = "equal" if int(row[2]) == frames else f"{frames} vs {row[2].strip()}"
        print(f"| {frames} | {r} | {svc_fps:.0f} ({chunks} chunks) | {frames / wall:.0f} | "
              f"{bag_fps:.0f} | {svc_fps / bag_fps:.3f} | {same} |")
    if ratios:
        print(f"| {n} | median | | | | {statistics.median(ratios):.3f} "
              f"({min(ratios):.3f}..{max(ratios):.3f}) | |")
EOF
fi

part stitch || exit 0
log "stitching: 20 episodes x 256 frames, one pass against windows"
rm -rf "$out/stitch"
"$bin/pn4d" synth --bag "$out/stitch" --episodes 20 --frames 256 --points 1024 --seed 7 \
  --first-episode 100000 --quiet
echo
echo "| window / overlap | frame accuracy | edit | F1@50 |"
echo "|---|---:|---:|---:|"
for wo in "256 0" "128 32" "64 16" "32 8" "16 4"; do
  set -- $wo
  "$bin/pn4d" batch --bag "$out/stitch" --window "$1" --overlap "$2" >"$out/stitch-$1.md" 2>/dev/null
  acc=$(awk -F'|' '/frame accuracy/ {gsub(/ /,"",$3); print $3}' "$out/stitch-$1.md")
  edit=$(awk -F'|' '/^\| edit/ {gsub(/ /,"",$3); print $3}' "$out/stitch-$1.md")
  f1=$(awk -F'|' '/F1@50/ {gsub(/ /,"",$3); print $3}' "$out/stitch-$1.md")
  echo "| $1 / $2 | $acc | $edit | $f1 |"
done
