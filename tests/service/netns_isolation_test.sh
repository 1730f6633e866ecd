#!/usr/bin/env bash
# scripts/netns-exec.sh makes each command a host of its own for shared
# memory as well as for sockets (docs/design/service.md, "Notes"): two
# commands it runs side by side on one DDS domain, both on the pn4d_shm
# profile (discovery through shared memory alone), must not discover each
# other. Before the private /dev/shm they did: ctest's concurrent tests
# then labelled each other's frames.
#   1. Host A: pn4d-serve on domain D, pn4d_shm, telemetry every 200 ms;
#      a monitor beside it on A reads a report (the control: discovery
#      works where it should, so step 2 cannot pass for another reason).
#   2. Host B, at the same time: a monitor on the same domain and profile
#      reads no report within its timeout.
# Usage: netns_isolation_test.sh BIN_DIR   (from the repository root; root)
set -euo pipefail
bin=${1:?usage: netns_isolation_test.sh BIN_DIR}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
domain=$(( 100 + $$ % 100 ))
profile=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_shm)
"$bin/pn4d" init-model --preset tiny --seed 3 --out "$work/tiny.pn4d" > /dev/null
# Host A: the service for 16 s, and the control monitor.
scripts/netns-exec.sh bash -c '
  bin=$1; work=$2; domain=$3; shift 3
  "$bin/pn4d-serve" -c config/serve.textproto -m "$work/tiny.pn4d" --domain "$domain" "$@" \
    --telemetry-period-ms 200 --log-level warn > "$work/serve.log" 2>&1 & s=$!
  "$bin/pn4d" monitor --domain "$domain" "$@" --count 1 --timeout 10 --no-labels \
    > "$work/monitor_a.txt" 2>&1; echo $? > "$work/monitor_a.rc"
  sleep 10; kill -INT $s; wait $s' host-a "$bin" "$work" "$domain" "${profile[@]}" &
host_a=$!
sleep 2
# Host B: the same domain and profile, another namespace.
set +e
scripts/netns-exec.sh "$bin/pn4d" monitor --domain "$domain" "${profile[@]}" --count 1 --timeout 8 \
  --no-labels > "$work/monitor_b.txt" 2>&1
rc_b=$?
set -e
wait $host_a
rc_a=$(cat "$work/monitor_a.rc")
fail=0
if [ "$rc_a" != 0 ]; then
  echo "FAIL: the monitor on the service's own host read no report (rc $rc_a): the control failed" >&2
  cat "$work/monitor_a.txt" "$work/serve.log" >&2
  fail=1
fi
if [ "$rc_b" = 0 ]; then
  echo "FAIL: a monitor in another network namespace read the service's telemetry over shared memory:" >&2
  echo "      scripts/netns-exec.sh no longer gives each command its own /dev/shm" >&2
  cat "$work/monitor_b.txt" >&2
  fail=1
fi
[ $fail = 0 ] && echo "netns isolation: host A's monitor read a report, host B's read none (rc $rc_b)"
exit $fail
