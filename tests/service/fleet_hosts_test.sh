#!/usr/bin/env bash
# The fleet across hosts (docs/design/fleet.md): three replicas and a robot,
# each its own network namespace with its own address on one bridge
# (scripts/perf-fleet.sh, one run). Every frame is labelled, with the robot
# filtering on its side and without; and writer-side filtering holds: with
# it, the frames cross the network about once, so the bytes per frame to the
# replicas are under half of what they are without it (once per replica).
#   fleet_hosts_test.sh BUILD_DIR   (as root)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
table=$("$root/scripts/perf-fleet.sh" "$1" 1 0)
echo "$table"
row() { grep "| 1 | $1 side |" <<<"$table"; }
field() { awk -F'|' -v n="$2" '{ gsub(/ /, "", $n); print $n }' <<<"$1"; }
for mode in writer reader; do
  r=$(row "$mode") || { echo "FAIL: no $mode-side row"; exit 1; }
  [ "$(field "$r" 4)" = "$(field "$r" 5)" ] ||
    { echo "FAIL: $mode side: $(field "$r" 5) of $(field "$r" 4) frames labelled"; exit 1; }
done
writer=$(field "$(row writer)" 10)
reader=$(field "$(row reader)" 10)
[ $((writer * 2)) -lt "$reader" ] ||
  { echo "FAIL: $writer B/frame with writer-side filtering, $reader without"; exit 1; }
echo "fleet across hosts: every frame labelled; $writer B/frame filtered at the robot, $reader not"
