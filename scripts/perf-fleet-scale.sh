#!/usr/bin/env bash
# How the fleet's own traffic grows with replicas (docs/design/fleet.md,
# "Scale"): N pn4d-serve replicas (the `tiny` preset), each on a
# network-namespace host of its own on one bridge, UDP only, lease 1000 ms.
#  1. Idle: the bytes the bridge carries in IDLE_S seconds with no robot:
#     discovery (participant announcements every lease / 3, endpoint
#     discovery), membership, telemetry and reliable heartbeats.
#  2. Loaded: a robot host runs `pn4d loadgen` with STREAMS streams at 1 Hz
#     (256 points) for 10 s; frames sent, frames labelled.
# For N in REPLICAS (default "2 4 8 16"). Inside a private network namespace.
#   scripts/perf-fleet-scale.sh BUILD_DIR [STREAMS] [IDLE_S] [REPLICAS...]
set -euo pipefail
build="$(cd "${1:?usage: perf-fleet-scale.sh BUILD_DIR [STREAMS] [IDLE_S] [REPLICAS...]}" && pwd)"
streams="${2:-1000}"
idle="${3:-10}"
shift $(($# < 3 ? $# : 3))
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(2 4 8 16)
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "perf-fleet-scale.sh: needs root (network namespaces)" >&2; exit 2; }
exec unshare --net --mount --fork -- bash -s "$root" "$build" "$streams" "$idle" "${counts[@]}" <<'INNER'
set -euo pipefail
root="$1"; build="$2"; streams="$3"; idle="$4"; shift 4
max=0; for n in "$@"; do [ "$n" -gt "$max" ] && max=$n; done
hosts=(); for i in $(seq 0 $((max - 1))); do hosts+=("r$i"); done
source "$root/scripts/lib/netns-hosts.bash"
netns_hosts_up "${hosts[@]}" robot
tmp=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
"$build/bin/pn4d" init-model --preset tiny --out "$tmp/tiny.pn4d" >/dev/null
cat >"$tmp/udp.xml" <<'XML'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
<transport_descriptors><transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type>
<sendBufferSize>4194304</sendBufferSize><receiveBufferSize>4194304</receiveBufferSize>
</transport_descriptor></transport_descriptors>
<participant profile_name="udp"><rtps><userTransports><transport_id>udp</transport_id>
</userTransports><useBuiltinTransports>false</useBuiltinTransports></rtps></participant>
</profiles></dds>
XML
domain=$((1 + $$ % 200))
# Bytes through the bridge: what every host's link received from it.
bridge_bytes() { awk '$1 ~ /^v-/ { s += $10 } END { print s + 0 }' /proc/net/dev; }
echo "| replicas | idle bytes/s on the bridge | per replica | streams | sent | labelled |"
echo "|---:|---:|---:|---:|---:|---:|"
for n in "$@"; do
  pids=()
  for i in $(seq 0 $((n - 1))); do
    cat >"$tmp/r$i.textproto" <<CFG
service_id: "r$i"
model: "$tmp/tiny.pn4d"
domain_id: $domain
dds_profiles_file: "$tmp/udp.xml"
dds_participant_profile: "udp"
pipeline { workers: 1 idle_timeout_ms: 60000 max_sessions: 4096 }
fleet { enabled: true lease_ms: 1000 settle_ms: 1000 }
CFG
    ip netns exec "r$i" "$build/bin/pn4d-serve" -c "$tmp/r$i.textproto" --log-level warn \
      >"$tmp/r$i.log" 2>&1 &
    pids+=($!)
  done
  sleep 5
  b0=$(bridge_bytes); sleep "$idle"; b1=$(bridge_bytes)
  rate=$(( (b1 - b0) / idle ))
  ip netns exec robot "$build/bin/pn4d" loadgen --domain "$domain" --dds-profiles "$tmp/udp.xml" \
    --dds-profile udp -m "$streams" -r 1 -d 10 -p 256 --drain-timeout 10 --json "$tmp/lg.json" \
    >"$tmp/lg.txt" 2>&1 || true
  read -r sent labelled < <(python3 -c 'import json,sys; s=json.load(open(sys.argv[1]))["steps"][0]; print(s["sent"], s["labelled"])' "$tmp/lg.json" 2>/dev/null || echo "0 0")
  echo "| $n | $rate | $((rate / n)) | $streams | $sent | $labelled |"
  kill -INT "${pids[@]}" 2>/dev/null || true
  for p in "${pids[@]}"; do timeout 10 tail --pid="$p" -f /dev/null || kill -9 "$p" 2>/dev/null || true; done
  sleep 2
done
INNER
