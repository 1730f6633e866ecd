#!/usr/bin/env bash
# Where the service's time goes under load: `perf record` of pn4d-serve and
# of the `pn4d loadgen` client while M streams run at R Hz, then the top of
# each profile (self time by symbol) — the evidence behind the "what the
# profile shows" lines of docs/performance.md. Runs inside a private
# network namespace (re-executes itself under scripts/netns-exec.sh).
#   scripts/perf-profile.sh [BUILD_DIR] [OUT_DIR] [STREAMS] [RATE_HZ] [SECONDS]
set -euo pipefail
build=${1:-build}
out=${2:-perf-results/profile-$(date -u +%Y%m%dT%H%M%SZ)}
streams=${3:-8}
rate=${4:-10}
seconds=${5:-10}
bin=$build/bin
command -v perf >/dev/null || { echo "perf-profile.sh: needs perf" >&2; exit 2; }
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 "$0" "$build" "$out" "$streams" "$rate" "$seconds"
fi
mkdir -p "$out"
domain=$(( 150 + $$ % 50 ))
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
"$bin/pn4d-serve" -c config/serve.textproto -m "$out/small.pn4d" --offline-model "$out/small.pn4d" \
  --domain "$domain" --workers 2 \
  --log-level warn > "$out/serve.log" 2>&1 &
serve=$!
sleep 1
perf record -F 499 -g -o "$out/serve.perf" -p "$serve" -- sleep $(( seconds + 4 )) 2>/dev/null &
rec=$!
perf record -F 499 -g -o "$out/loadgen.perf" -- \
  "$bin/pn4d" loadgen --domain "$domain" --streams "$streams" --rate "$rate" --duration "$seconds" \
  --json "$out/loadgen.json" > "$out/loadgen.md" 2>/dev/null || true
wait $rec || true
kill -INT $serve; wait $serve || true
for p in serve loadgen; do
  echo "## $p: top self time"
  perf report -i "$out/$p.perf" --stdio --no-children --sort comm,dso,symbol --percent-limit 1.5 \
    2>/dev/null | grep -E '^ +[0-9]' | head -25
done | tee "$out/profile.md"
