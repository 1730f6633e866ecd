#!/usr/bin/env bash
# Runs a command as a private host: in its own network namespace with only
# loopback up, so that DDS discovery and every socket stay on this machine,
# and with its own /dev/shm, so that Fast DDS's shared-memory transport
# stays inside it too. Used by ctest for integration tests and by the
# scripts that run demos and load tests.
#
# Why /dev/shm: a network namespace does not confine shared memory. Fast DDS
# keeps its shared-memory ports (discovery included, under the pn4d_shm
# profile) as files and named semaphores in /dev/shm, named after the
# domain's port numbers. Two tests that ctest runs side by side on the same
# domain id then discover each other across their namespaces and label each
# other's frames (seen: a replay of 40 frames counted 78 labels). The mount
# namespace is private (unshare's default propagation), and /run/netns
# is a tmpfs of its own too: the hosts a test makes with `ip netns add`
# (scripts/lib/netns-hosts.bash) are its own, and vanish with the command.
set -euo pipefail
if [ $# -eq 0 ]; then
  echo "usage: netns-exec.sh COMMAND [ARGS...]" >&2
  exit 2
fi
exec unshare --net --mount --fork -- bash -c '
  mount -t tmpfs -o mode=1777 pn4d-shm /dev/shm
  mkdir -p /run/netns
  mount -t tmpfs -o mode=0755 pn4d-netns /run/netns
  ip link set lo up
  ip link set lo multicast on
  exec "$@"' netns-exec "$@"
