#!/usr/bin/env bash
# Runs a command inside a private network namespace with only loopback up, so
# that DDS discovery and every socket stay on this machine. Used by ctest for
# integration tests and by the scripts that run demos and load tests.
set -euo pipefail
if [ $# -eq 0 ]; then
  echo "usage: netns-exec.sh COMMAND [ARGS...]" >&2
  exit 2
fi
exec unshare --net --fork -- bash -c 'ip link set lo up && ip link set lo multicast on && exec "$@"' netns-exec "$@"
