#!/usr/bin/env bash
# /healthz, /readyz and /metrics of pn4d-serve (docs/design/metrics.md),
# scraped by a real Prometheus (Debian `prometheus`), all inside this private
# network namespace:
# - /healthz answers 200 at once; /readyz answers 503 while the replica
#   settles into its fleet, then 200;
# - Prometheus scrapes pn4d-serve while `pn4d replay` runs; its HTTP API's
#   pn4d_frames_processed_total and the end-to-end histogram's count equal
#   the labels the client counted;
# - no stream id appears in /metrics (bounded cardinality);
# - a second daemon on the same port fails with one clear line.
#   metrics_prometheus_test.sh BIN_DIR   (run under scripts/netns-exec.sh)
set -euo pipefail
bin="$1"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
command -v prometheus >/dev/null ||
  { echo "FAIL: no prometheus binary: run scripts/install-deps.sh"; exit 1; }
tmp=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
# Shared memory crosses network namespaces: a domain of our own.
domain=$((1 + $$ % 200))
P=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_loopback --domain "$domain")
port=9464
url="http://127.0.0.1:$port"
code() { curl -s -o "$tmp/body" -w '%{http_code}' "$1" || true; }

"$bin/pn4d" init-model --preset tiny --out "$tmp/tiny.pn4d" >/dev/null
cat >"$tmp/serve.textproto" <<EOF
model: "$tmp/tiny.pn4d"
offline_model: ""
telemetry_period_ms: 200
fleet { enabled: true replica_id: "r0" settle_ms: 4000 }
metrics { port: $port address: "127.0.0.1" }
recording { enabled: true dir: "$tmp/store" }
EOF
"$bin/pn4d-serve" -c "$tmp/serve.textproto" "${P[@]}" --log-level warn >"$tmp/serve.log" 2>&1 &
serve=$!

for _ in $(seq 100); do [ "$(code "$url/healthz")" = 200 ] && break; sleep 0.05; done
[ "$(code "$url/healthz")" = 200 ] || { echo "FAIL: /healthz never answered 200"; cat "$tmp/serve.log"; exit 1; }
# Before settling come loading the model and opening the DDS endpoints,
# also 503 (seen on a busy CI machine): wait those stages out; then the
# replica is settling, for 4 s.
first=$(code "$url/readyz")
for _ in $(seq 100); do
  [ "$first" = 503 ] && grep -Eq 'model not loaded yet|DDS endpoints not open yet' "$tmp/body" ||
    break
  sleep 0.05
  first=$(code "$url/readyz")
done
[ "$first" = 503 ] && grep -q 'not settled' "$tmp/body" ||
  { echo "FAIL: /readyz during settle_ms: $first $(cat "$tmp/body")"; exit 1; }
for _ in $(seq 200); do [ "$(code "$url/readyz")" = 200 ] && break; sleep 0.1; done
[ "$(code "$url/readyz")" = 200 ] || { echo "FAIL: /readyz never ready: $(cat "$tmp/body")"; exit 1; }
[ "$(code "$url/nothing")" = 404 ] || { echo "FAIL: an unknown path did not answer 404"; exit 1; }

# The same port again: one clear line, exit 2.
if "$bin/pn4d-serve" -c "$tmp/serve.textproto" "${P[@]}" >"$tmp/second.log" 2>&1; then
  echo "FAIL: a second daemon on port $port started"; exit 1
fi
grep -q "cannot listen on 127.0.0.1:$port" "$tmp/second.log" ||
  { echo "FAIL: unclear error for a taken port:"; cat "$tmp/second.log"; exit 1; }

cat >"$tmp/prometheus.yml" <<EOF
global: {scrape_interval: 1s, scrape_timeout: 1s}
scrape_configs:
  - job_name: pn4d
    static_configs: [{targets: ["127.0.0.1:$port"]}]
EOF
prometheus --config.file="$tmp/prometheus.yml" --storage.tsdb.path="$tmp/tsdb" \
  --web.listen-address=127.0.0.1:9090 >"$tmp/prometheus.log" 2>&1 &
prom=$!
for _ in $(seq 150); do [ "$(code http://127.0.0.1:9090/-/ready)" = 200 ] && break; sleep 0.2; done
[ "$(code http://127.0.0.1:9090/-/ready)" = 200 ] ||
  { echo "FAIL: Prometheus never ready"; tail -20 "$tmp/prometheus.log"; exit 1; }

timeout 120 "$bin/pn4d" replay --robots 3 --rate 20 --episodes 1 --frames 40 --points 256 "${P[@]}" \
  >"$tmp/replay.md" 2>"$tmp/replay.log" ||
  { echo "FAIL: replay"; cat "$tmp/replay.log" "$tmp/serve.log"; exit 1; }
labelled=$(awk -F'|' '$2 ~ /^ total / { gsub(/ /, "", $4); print $4 }' "$tmp/replay.md")
[ -n "$labelled" ] && [ "$labelled" -gt 0 ] || { echo "FAIL: no labels"; cat "$tmp/replay.md"; exit 1; }

query() {  # query PROMQL: the single result's value, or empty
  curl -s -G http://127.0.0.1:9090/api/v1/query --data-urlencode "query=$1" | python3 -c '
import json, sys
r = json.load(sys.stdin)["data"]["result"]
print(r[0]["value"][1] if len(r) == 1 else "")'
}
processed="" e2e=""
for _ in $(seq 60); do
  processed=$(query 'pn4d_frames_processed_total{job="pn4d"}')
  e2e=$(query 'pn4d_latency_seconds_count{job="pn4d",stage="end_to_end"}')
  [ "$processed" = "$labelled" ] && [ "$e2e" = "$labelled" ] && break
  sleep 0.5
done
[ "$processed" = "$labelled" ] ||
  { echo "FAIL: Prometheus has $processed frames processed, the client counted $labelled"; exit 1; }
[ "$e2e" = "$labelled" ] ||
  { echo "FAIL: end-to-end histogram count $e2e, the client counted $labelled"; exit 1; }
[ "$(query 'up{job="pn4d"}')" = 1 ] || { echo "FAIL: Prometheus's up is not 1"; exit 1; }
recorded="" bytes=""
for _ in $(seq 60); do
  recorded=$(query 'pn4d_recording_frames_total{job="pn4d"}')
  bytes=$(query 'pn4d_recording_store_bytes{job="pn4d"}')
  [ "$recorded" = "$labelled" ] && break
  sleep 0.5
done
[ "$recorded" = "$labelled" ] ||
  { echo "FAIL: Prometheus has $recorded frames recorded, the client counted $labelled labelled"; exit 1; }
python3 -c "import sys; sys.exit(0 if float('$bytes') > 0 else 1)" ||
  { echo "FAIL: pn4d_recording_store_bytes is '$bytes' with $recorded frames recorded"; exit 1; }

curl -s "$url/metrics" >"$tmp/metrics.txt"
for id in $(awk -F'|' 'NR > 2 && $2 !~ /^ total / { gsub(/ /, "", $2); print $2 }' "$tmp/replay.md"); do
  if grep -q -- "$id" "$tmp/metrics.txt"; then echo "FAIL: stream id $id in /metrics"; exit 1; fi
done
series=$(grep -vc '^#' "$tmp/metrics.txt")

kill -INT "$serve"
wait "$serve" || { echo "FAIL: pn4d-serve exited $?"; cat "$tmp/serve.log"; exit 1; }
kill "$prom"
wait "$prom" || true
echo "metrics: /healthz, /readyz (503 while settling, then 200); Prometheus counted $processed" \
  "frames processed, the client $labelled labels; $series series, no stream ids"
