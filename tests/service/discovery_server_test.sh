#!/usr/bin/env bash
# Discovery without multicast (docs/design/fleet.md): inside a private
# network namespace whose loopback has multicast off, over UDP only, a
# replica and robots find each other through two `pn4d discovery` servers;
# with the first server stopped, a new robot still finds the replica through
# the second; without the server list, it finds nothing.
#   discovery_server_test.sh BIN_DIR   (run under scripts/netns-exec.sh)
set -euo pipefail
bin="$1"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
tmp=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
ip link set lo multicast off
P=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_loopback --domain 7)
servers="127.0.0.1:11811;127.0.0.1:11812"
"$bin/pn4d" discovery --id 0 --listen 127.0.0.1:11811 --domain 7 2>"$tmp/s0.log" & s0=$!
"$bin/pn4d" discovery --id 1 --listen 127.0.0.1:11812 --domain 7 2>"$tmp/s1.log" & s1=$!
sleep 1
model="$tmp/tiny.pn4d"
"$bin/pn4d" init-model --preset tiny --out "$model" >/dev/null
"$bin/pn4d-serve" -m "$model" "${P[@]}" --discovery-server "$servers" --log-level warn \
  >"$tmp/serve.log" 2>&1 & serve=$!
sleep 2
replay() {  # replay LOG [flags...]: 2 robots x 20 frames; prints the summary line
  local log=$1; shift
  timeout 60 "$bin/pn4d" replay --robots 2 --rate 20 --episodes 1 --frames 20 --points 256 \
    "${P[@]}" "$@" >"$log.md" 2>"$log"
}
replay "$tmp/both" --discovery-server "$servers" ||
  { echo "FAIL: no labels through both servers"; cat "$tmp/both" "$tmp/serve.log"; exit 1; }
grep -q '| total | 40 | 40 |' "$tmp/both.md" || { echo "FAIL: not every frame labelled"; cat "$tmp/both.md"; exit 1; }
kill -INT "$s0"; wait "$s0"
replay "$tmp/second" --discovery-server "$servers" ||
  { echo "FAIL: no labels through the second server alone"; cat "$tmp/second"; exit 1; }
grep -q '| total | 40 | 40 |' "$tmp/second.md" || { echo "FAIL: not every frame labelled"; cat "$tmp/second.md"; exit 1; }
if replay "$tmp/none"; then
  echo "FAIL: a robot without the server list found the replica: multicast was not off"; exit 1
fi
grep -q 'no pn4d-serve reader matched' "$tmp/none" || { echo "FAIL: unexpected refusal:"; cat "$tmp/none"; exit 1; }
kill -INT "$serve" "$s1"
wait "$serve"
echo "discovery server: two servers, either serves; multicast off, none is no discovery"
