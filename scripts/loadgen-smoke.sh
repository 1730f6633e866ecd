#!/usr/bin/env bash
# CI smoke check of the load path (ctest: loadgen_smoke, inside a private
# network namespace): a pn4d-serve with a random `small` model, then a short
# `pn4d loadgen` in native PointFrame and in ROS 2 PointCloud2 form. Passes
# when every frame is accounted for (lost = 0) and every stream got labels;
# latency is not checked here (that belongs to scripts/perf-service.sh).
# Usage: scripts/loadgen-smoke.sh BIN_DIR     (run from the repository root)
set -euo pipefail
if [ $# -ne 1 ] || [ ! -x "$1/pn4d" ] || [ ! -x "$1/pn4d-serve" ]; then
  echo "usage: loadgen-smoke.sh BIN_DIR (holding pn4d and pn4d-serve)" >&2
  exit 2
fi
bin=$1
work=$(mktemp -d)
serve_pid=
cleanup() {
  if [ -n "$serve_pid" ]; then kill -INT "$serve_pid" 2>/dev/null || true; wait "$serve_pid" || true; fi
  rm -rf "$work"
}
trap cleanup EXIT
# Shared-memory discovery is not confined by the network namespace: a domain
# of our own keeps a concurrent test's participants out.
domain=$(( 100 + $$ % 100 ))

"$bin/pn4d" init-model --preset small --seed 1 --out "$work/model.pn4d" >/dev/null
"$bin/pn4d-serve" -c config/serve.textproto -m "$work/model.pn4d" --offline-model "$work/model.pn4d" --domain "$domain" \
  --pointcloud2 pn4d/loadgen/points --frame-id-streams --log-level warn >"$work/serve.log" 2>&1 &
serve_pid=$!

check() {  # JSON report: lost 0 and streams_with_labels == streams in every step
  python3 - "$1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
for s in r["steps"]:
    assert s["lost"] == 0, f"lost {s['lost']}"
    assert s["streams_with_labels"] == s["streams"], f"{s['streams_with_labels']}/{s['streams']} streams labelled"
    assert s["sent"] == s["labelled"] + s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"] + sum(s["refused"].values())
    # the slowest 1% of the labelled frames, attributed
    assert s["tail"]["frames"] == max(1, (s["labelled"] + 99) // 100), s["tail"]
    assert s["tail"]["non_compute_min_ms"] <= s["latency"]["non_compute"]["max_ms"] + 1e-3, s["tail"]
if "warmup" in r:  # --warmup-s: its frames are accounted apart, none in the steps
    w = r["warmup"]
    assert w["lost"] == 0 and w["sent"] > 0 and w["sent"] == w["labelled"] + w["dropped"], w
    assert w["end_to_end"]["samples"] == w["labelled"], w
print(f"ok: {r['format']}: sent {sum(s['sent'] for s in r['steps'])}, lost 0, every stream labelled")
PY
}

"$bin/pn4d" loadgen --domain "$domain" --streams 4 --rate 10 --duration 8 \
  --json "$work/native.json"
check "$work/native.json"
"$bin/pn4d" loadgen --domain "$domain" --streams 2 --rate 5 --duration 4 --format pointcloud2 \
  --warmup-s 1 --stream-prefix lg-pc2- --json "$work/pc2.json"
check "$work/pc2.json"
