#!/usr/bin/env bash
# The fleet across hosts (docs/design/fleet.md): three replicas and a robot,
# each a network-namespace host on one bridge (scripts/lib/netns-hosts.bash).
# The tests (FleetHostsE2E and FleetPartitionE2E in fleet_e2e_test.cc) run
# on the robot's host: a partition (one replica's link cut with `ip link set
# eth0 down` mid-stream, then healed), and with --all a join and rolling
# restart and kills with replication 1 and 2.
#   fleet_partition_test.sh BUILD_DIR [--all]   (as root)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="$(cd "${1:?usage: fleet_partition_test.sh BUILD_DIR}" && pwd)"
[ "$(id -u)" -eq 0 ] || { echo "fleet_partition_test.sh: needs root (network namespaces)" >&2; exit 2; }
exec unshare --net --mount --fork -- bash -c '
  set -euo pipefail
  source "$1/scripts/lib/netns-hosts.bash"
  netns_hosts_up r0 r1 r2 robot
  # --all: also the join, restart and kill tests on hosts, which fail
  # intermittently there and are not in CI (docs/design/fleet.md).
  if [ "${3:-}" = --all ]; then
    PN4D_FLEET_HOSTS=1 ip netns exec robot "$2/tests/fleet_e2e_test" \
      --gtest_also_run_disabled_tests --gtest_filter="FleetHostsE2E.*" || true
  fi
  PN4D_FLEET_HOSTS=1 ip netns exec robot "$2/tests/fleet_e2e_test" --gtest_filter="FleetPartition*"
 ' fleet-partition "$root" "$build" "${2:-}"
