#!/usr/bin/env bash
# The service half of the performance record (docs/performance.md), all in
# one run so that every ratio compares figures measured side by side:
#   1. engine alone, all cores (pn4d-bench-capacity), and one stream over
#      10,000 frames (step time and RSS at 150 and 10,000);
#   2. libtorch eager on the same weights (pn4d-bench-torch), 1 and 2 threads;
#   3. raw Fast DDS PointFrame ping-pong of the loadgen's frame size;
#   4. pn4d-serve under `pn4d loadgen`: one stream (the single-frame
#      latency), a capacity ramp, half capacity, and 64 streams x 10 Hz;
#   5. the other inputs at load: ROS 2 PointCloud2 at half capacity, and
#      LiDAR-size frames (50k-130k points), native and PointCloud2 (with the
#      raw DDS ping-pong of a LiDAR-size frame in phase 3);
# then the ratios against the issue's targets (summary.md).
# Everything runs inside a private network namespace (re-executes itself
# under scripts/netns-exec.sh). Run from the repository root:
#   scripts/perf-service.sh [BUILD_DIR] [OUT_DIR]
# Environment: QUICK=1 shortens every phase (a check of the script, not a
# measurement); STEP_S (default 10) is the seconds per loadgen step;
# P99_TARGET_MS (default 25, a quarter of a 10 Hz robot's frame period) is
# the ramp's latency bound for capacity; SERVICE_ONLY=1 reruns phase 4 (and
# the engine-alone run beside it) into an OUT_DIR that holds phases 1-3.
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve pn4d-bench-capacity pn4d-bench-dds; do
  [ -x "$bin/$b" ] || { echo "perf-service.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 QUICK="${QUICK:-}" \
    STEP_S="${STEP_S:-}" P99_TARGET_MS="${P99_TARGET_MS:-}" \
    SERVICE_ONLY="${SERVICE_ONLY:-}" "$0" "$build" "$out"
fi
mkdir -p "$out"
step_s=${STEP_S:-10}
cap_s=10; long_frames=10000; reps=41; fleet_s=$step_s
if [ -n "${QUICK:-}" ]; then step_s=2; cap_s=2; long_frames=300; reps=5; fleet_s=3; fi
domain=$(( 150 + $$ % 50 ))
log() { echo "== $*" >&2; }

{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(hostname), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "busiest processes at start (top):"
  top -bn1 | sed -n '8,14p'
} >> "$out/machine.txt"
cat "$out/machine.txt" >&2

"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null

if [ -z "${SERVICE_ONLY:-}" ]; then
log "engine alone: all cores, then one stream over $long_frames frames"
"$bin/pn4d-bench-capacity" --preset small --seconds "$cap_s" --long-stream --long-frames "$long_frames" \
  --json "$out/engine_capacity.json" | tee "$out/engine_capacity.md"

if [ -x "$bin/pn4d-bench-torch" ]; then
  for t in 1 2; do
    log "libtorch eager vs engine, $t thread(s)"
    "$bin/pn4d-bench-torch" --preset small --threads "$t" --reps "$reps" --clip-reps 2 \
      --json "$out/torch_t$t.json" | tee "$out/torch_t$t.md"
  done
fi

log "raw Fast DDS PointFrame ping-pong, 1024 points"
"$bin/pn4d-bench-dds" --points 1024 --reps $(( reps * 50 )) --domain "$domain" \
  --json "$out/dds_rtt.json" | tee "$out/dds_rtt.md"
log "the same with the labels' QoS (reliable) both ways"
"$bin/pn4d-bench-dds" --points 1024 --reps $(( reps * 50 )) --domain "$domain" --reliable \
  --json "$out/dds_rtt_reliable.json" | tee "$out/dds_rtt_reliable.md"

log "raw Fast DDS PointFrame ping-pong, LiDAR size (124,000 points, 1.5 MB)"
"$bin/pn4d-bench-dds" --points 124000 --reps $(( reps * 5 )) --domain "$domain" \
  --json "$out/dds_rtt_lidar.json" | tee "$out/dds_rtt_lidar.md"

fi

log "pn4d-serve (2 workers) under pn4d loadgen"
# 128 sessions: the phases' streams (1 + 8 + 8 + up to 64) stay open until the
# idle timeout and must not push the fleet over the session limit.
"$bin/pn4d-serve" -c config/serve.textproto -m "$out/small.pn4d" --domain "$domain" --workers 2 \
  --offline-model "$out/small.pn4d" \
  --max-sessions 128 --pointcloud2 pn4d/loadgen/points --frame-id-streams \
  --log-level warn > "$out/serve.log" 2>&1 &
serve=$!
trap 'kill -INT $serve 2>/dev/null || true; wait $serve 2>/dev/null || true' EXIT
lg() { "$bin/pn4d" loadgen --domain "$domain" "$@"; }

lg --streams 1 --rate 10 --duration "$step_s" --stream-prefix single- \
  --json "$out/single.json" --plots "$out/single" | tee "$out/single.md" || true
# Engine alone again, next to the ramp: on a shared machine the load of the
# first measurement may not be the load of this one; the summary takes the
# higher of the two (the stricter pipeline efficiency).
"$bin/pn4d-bench-capacity" --preset small --seconds "$cap_s" --json "$out/engine_capacity_2.json" \
  | tee "$out/engine_capacity_2.md"
# Capacity: 8 streams, per-stream rate up by 1.25x from 10 Hz until two
# steps in a row have a drop or p99 over the target, then three steps that
# bisect between the highest passing and the lowest failing rate.
lg --streams 8 --ramp --ramp-start 10 --ramp-factor 1.25 --ramp-max 400 \
  --p99-target-ms "${P99_TARGET_MS:-25}" --failures-to-stop 2 --ramp-refine 3 \
  --duration "$step_s" --stream-prefix ramp- --json "$out/ramp.json" --plots "$out/ramp" \
  | tee "$out/ramp.md" || true
half=$(python3 -c "import json; r=json.load(open('$out/ramp.json')); print(max(r['capacity_fps'],8.0)/2/8)")
# CPU seconds of the service and of the load generator over this phase
# (utime + stime from /proc), for the per-frame cost beside the engine step.
cpu_s() { awk -v t="$(getconf CLK_TCK)" '{printf "%.3f", ($14 + $15) / t}' "/proc/$1/stat"; }
serve_cpu0=$(cpu_s $serve)
/usr/bin/time -f "%U %S" -o "$out/half_loadgen_cpu.txt" "$bin/pn4d" loadgen --domain "$domain" \
  --streams 8 --rate "$half" --duration "$step_s" --stream-prefix half- \
  --json "$out/half.json" | tee "$out/half.md" || true
echo "$serve_cpu0 $(cpu_s $serve)" > "$out/half_serve_cpu.txt"
# The fleet target: 64 x 10 Hz if within capacity, else the largest fleet at
# 10 Hz that is.
fleet=$(python3 -c "import json; r=json.load(open('$out/ramp.json')); print(max(1, min(64, int(r['capacity_fps'] // 10))))")
lg --streams "$fleet" --rate 10 --duration "$fleet_s" --stream-prefix fleet- \
  --json "$out/fleet64.json" --plots "$out/fleet64" | tee "$out/fleet64.md" || true
log "other inputs: PointCloud2 at half capacity, LiDAR-size frames native and PointCloud2"
lg --streams 8 --rate "$half" --format pointcloud2 --duration "$step_s" --stream-prefix pc2- \
  --json "$out/pc2_half.json" | tee "$out/pc2_half.md" || true
# Four LiDARs at 10 Hz: 60 MB/s of points into the service.
lg --streams 4 --rate 10 --lidar --pool-frames 16 --duration "$step_s" --stream-prefix lidar- \
  --json "$out/lidar.json" | tee "$out/lidar.md" || true
lg --streams 4 --rate 10 --lidar --pool-frames 16 --format pointcloud2 --duration "$step_s" \
  --stream-prefix lidar-pc2- --json "$out/lidar_pc2.json" | tee "$out/lidar_pc2.md" || true
kill -INT $serve; wait $serve || true; trap - EXIT

echo "load average at end: $(cut -d" " -f1-3 /proc/loadavg)" >> "$out/machine.txt"
python3 scripts/perf-summary.py "$out" | tee "$out/summary.md"
