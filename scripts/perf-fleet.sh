#!/usr/bin/env bash
# The fleet's intake cost (docs/design/fleet.md, docs/performance.md): the
# bytes that cross the network for the same frames, with pn4d's fleet filter
# on the robots' side (writer-side filtering) and without it (as a ROS 2
# robot publishes). Three replicas and one robot host, each its own network
# namespace on one bridge, inside a private namespace: nothing leaves it.
# Prints one markdown table; each row is one run, both modes interleaved.
# Then how long a moved stream goes unlabelled, over MOVES kills (kill -9)
# and as many stops (SIGTERM) of a replica (tests/service/fleet_e2e_test.cc,
# MeasureFailoverAndHandOverGaps).
#   scripts/perf-fleet.sh BUILD_DIR [RUNS] [MOVES]
set -euo pipefail
build="${1:?usage: perf-fleet.sh BUILD_DIR [RUNS]}"
runs="${2:-3}"
moves="${3:-20}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "perf-fleet.sh: needs root (network namespaces)" >&2; exit 2; }
unshare --net --mount --fork -- bash -s "$root" "$build" "$runs" <<'INNER'
set -euo pipefail
root="$1"; build="$(cd "$2" && pwd)"; runs="$3"
source "$root/scripts/lib/netns-hosts.bash"
netns_hosts_up r0 r1 r2 robot
tmp=$(mktemp -d)
# No replica outlives the run, whatever stops it.
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
model="$tmp/tiny.pn4d"
"$build/bin/pn4d" init-model --preset tiny --out "$model" >/dev/null
# A domain of its own: shared memory is not confined by network namespaces,
# so another DDS run on this machine must not share the domain.
profile=(--dds-profiles "$root/config/dds/pn4d_profiles.xml" --dds-profile pn4d_default
         --domain $((1 + $$ % 200)))
# Bytes the bridge sent towards host $1 (the transmit side of its veth end).
rx() { awk -v dev="v-$1:" '$1 == dev { print $10 }' /proc/net/dev; }
echo "| run | robot filter | frames | labelled | bytes to r0 | bytes to r1 | bytes to r2 | total | per frame |"
echo "|---|---|---:|---:|---:|---:|---:|---:|---:|"
for run in $(seq 1 "$runs"); do
  for mode in writer reader; do
    pids=()
    for r in r0 r1 r2; do
      cat >"$tmp/$r.textproto" <<CFG
service_id: "$r"
model: "$model"
pipeline { workers: 1 idle_timeout_ms: 60000 }
fleet { enabled: true lease_ms: 1000 settle_ms: 1000 }
CFG
      ip netns exec "$r" "$build/bin/pn4d-serve" -c "$tmp/$r.textproto" "${profile[@]}" \
        --log-level warn >"$tmp/$r.log" 2>&1 &
      pids+=($!)
    done
    sleep 3
    flag=(); [ "$mode" = reader ] && flag=(--no-fleet-filter)
    before=($(rx r0) $(rx r1) $(rx r2))
    ip netns exec robot "$build/bin/pn4d" replay --robots 12 --rate 10 --episodes 1 --frames 30 \
      --points 1024 "${profile[@]}" "${flag[@]}" >"$tmp/replay.md" 2>"$tmp/replay.log"
    after=($(rx r0) $(rx r1) $(rx r2))
    labelled=$(awk -F"|" '$2 ~ /total/ { gsub(/ /, "", $4); print $4 }' "$tmp/replay.md")
    kill -INT "${pids[@]}"
    for p in "${pids[@]}"; do
      timeout 10 tail --pid="$p" -f /dev/null || kill -9 "$p" 2>/dev/null || true
    done
    frames=$((12 * 30))
    d0=$((after[0] - before[0])); d1=$((after[1] - before[1])); d2=$((after[2] - before[2]))
    total=$((d0 + d1 + d2))
    echo "| $run | $mode side | $frames | $labelled | $d0 | $d1 | $d2 | $total | $((total / frames)) |"
  done
done
INNER
[ "$moves" -gt 0 ] || exit 0
echo
PN4D_FLEET_MOVES="$moves" "$root/scripts/netns-exec.sh" "$build/tests/fleet_e2e_test" \
  --gtest_also_run_disabled_tests --gtest_filter='*MeasureFailoverAndHandOverGaps' 2>/dev/null |
  grep '^|'
