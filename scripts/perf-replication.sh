#!/usr/bin/env bash
# The compute cost of a warm standby (docs/design/fleet.md, replication 2):
# two pn4d-serve replicas on the `small` preset (random weights: the cost
# does not depend on them), the same load from `pn4d loadgen` (STREAMS
# robots at 10 Hz for 10 s, 1024 points), once with fleet.replication 1 and
# once with 2, interleaved, RUNS times. Reports the CPU seconds both
# replicas used (utime + stime from /proc) and the frames labelled, per run
# and the ratio 2 / 1 within each run. Inside a private network namespace.
#   scripts/perf-replication.sh BUILD_DIR [RUNS] [STREAMS]
set -euo pipefail
build="$(cd "${1:?usage: perf-replication.sh BUILD_DIR [RUNS] [STREAMS]}" && pwd)"
runs="${2:-3}"
streams="${3:-8}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
exec "$root/scripts/netns-exec.sh" bash -s "$root" "$build" "$runs" "$streams" <<'INNER'
set -euo pipefail
root="$1"; build="$2"; runs="$3"; streams="$4"
tmp=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
model="$tmp/small.pn4d"
"$build/bin/pn4d" init-model --preset small --out "$model" >/dev/null
domain=$((1 + $$ % 200))
ticks=$(getconf CLK_TCK)
cpu_ticks() { awk '{ print $14 + $15 }' "/proc/$1/stat"; }
echo "| run | replication | frames sent | labelled | replica CPU s | CPU ms per frame |"
echo "|---|---:|---:|---:|---:|---:|"
declare -A cpu
for run in $(seq 1 "$runs"); do
  for rep in 1 2; do
    pids=()
    for r in r0 r1; do
      cat >"$tmp/$r.textproto" <<CFG
service_id: "$r"
model: "$model"
domain_id: $domain
pipeline { workers: 1 idle_timeout_ms: 60000 }
fleet { enabled: true lease_ms: 1000 settle_ms: 1000 replication: $rep }
CFG
      "$build/bin/pn4d-serve" -c "$tmp/$r.textproto" --log-level warn >"$tmp/$r.log" 2>&1 &
      pids+=($!)
    done
    sleep 3
    before=0; for p in "${pids[@]}"; do before=$((before + $(cpu_ticks "$p"))); done
    "$build/bin/pn4d" loadgen --domain "$domain" -m "$streams" -r 10 -d 10 -p 1024 \
      --json "$tmp/lg.json" >"$tmp/lg.txt" 2>&1 || true
    after=0; for p in "${pids[@]}"; do after=$((after + $(cpu_ticks "$p"))); done
    kill -INT "${pids[@]}"; wait "${pids[@]}" || true
    read -r sent labelled < <(python3 - "$tmp/lg.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
s = r["steps"][0]
print(s["sent"], s["labelled"])
PY
)
    secs=$(awk -v t=$((after - before)) -v hz="$ticks" 'BEGIN { printf "%.2f", t / hz }')
    per=$(awk -v s="$secs" -v n="$labelled" 'BEGIN { printf "%.2f", (n > 0 ? 1000 * s / n : 0) }')
    cpu[$run,$rep]=$secs
    echo "| $run | $rep | $sent | $labelled | $secs | $per |"
    sleep 2  # the leases of this run's replicas
  done
done
echo
echo "| run | CPU ratio, replication 2 / 1 |"
echo "|---|---:|"
for run in $(seq 1 "$runs"); do
  awk -v a="${cpu[$run,2]}" -v b="${cpu[$run,1]}" -v r="$run" \
    'BEGIN { printf "| %d | %.2f |\n", r, (b > 0 ? a / b : 0) }'
done
INNER
