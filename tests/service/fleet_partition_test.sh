#!/usr/bin/env bash
# A network partition in a fleet (docs/design/fleet.md, "Partitions"): three
# replicas and a robot, each a network-namespace host on one bridge
# (scripts/lib/netns-hosts.bash); the test (FleetHostsE2E in
# fleet_e2e_test.cc) runs on the robot's host and cuts one replica's link
# with `ip link set eth0 down` mid-stream.
#   fleet_partition_test.sh BUILD_DIR   (as root)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="$(cd "${1:?usage: fleet_partition_test.sh BUILD_DIR}" && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "fleet_partition_test.sh: needs root (network namespaces)" >&2; exit 2; }
exec unshare --net --mount --fork -- bash -c '
  set -euo pipefail
  source "$1/scripts/lib/netns-hosts.bash"
  netns_hosts_up r0 r1 r2 robot
  PN4D_FLEET_HOSTS=1 ip netns exec robot "$2/tests/fleet_e2e_test" --gtest_filter="FleetHostsE2E.*"
' fleet-partition "$root" "$build"
