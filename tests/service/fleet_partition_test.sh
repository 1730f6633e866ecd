#!/usr/bin/env bash
# The fleet across hosts (docs/design/fleet.md): three replicas and a robot,
# each a network-namespace host on one bridge (scripts/lib/netns-hosts.bash).
# The tests (FleetHostsE2E and FleetPartition*E2E in fleet_e2e_test.cc) run
# on the robot's host: a join and rolling restart and kills with
# replication 1 and 2, the balanced assignment's 4/4/4 split, and a partition (one replica's link cut with `ip link
# set eth0 down` mid-stream, then healed) with the robot at a 20 s and at a
# 1 s DDS lease.
#   fleet_partition_test.sh BUILD_DIR   (as root)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="$(cd "${1:?usage: fleet_partition_test.sh BUILD_DIR}" && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "fleet_partition_test.sh: needs root (network namespaces)" >&2; exit 2; }
exec unshare --net --mount --fork -- bash -c '
  set -euo pipefail
  source "$1/scripts/lib/netns-hosts.bash"
  netns_hosts_up r0 r1 r2 robot
  PN4D_FLEET_HOSTS=1 ip netns exec robot "$2/tests/fleet_e2e_test" \
    --gtest_filter="FleetHostsE2E.*:FleetHostsBalancedE2E.*:FleetPartition*"
 ' fleet-partition "$root" "$build"
